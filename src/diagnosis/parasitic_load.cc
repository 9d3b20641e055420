#include "diagnosis/parasitic_load.h"

#include <cmath>
#include <stdexcept>

namespace hilstand {
namespace {

double probability_above(double threshold_a, double sigma_a, double mean_a) {
  if (!(sigma_a > 0)) return mean_a > threshold_a ? 1.0 : 0.0;
  return 0.5 * std::erfc((threshold_a - mean_a) / (sigma_a * std::sqrt(2.0)));
}

}  // namespace

double expected_samples_to_alarm(const DetectorSettings& s, double residual_sigma_a, double mean_a) {
  const double q = probability_above(s.threshold_a, residual_sigma_a, mean_a);
  if (q <= 0) return std::numeric_limits<double>::infinity();
  if (q >= 1) return s.consecutive_samples;
  const double qn = std::pow(q, s.consecutive_samples);
  return (1.0 - qn) / ((1.0 - q) * qn);
}

double expected_samples_to_end(const DetectorSettings& s, double residual_sigma_a, double mean_a) {
  // r <= T is -r >= -T: the start detector's formula on the mirrored residual.
  return expected_samples_to_alarm({-s.threshold_a, s.consecutive_samples}, residual_sigma_a, -mean_a);
}

double expected_false_alarms_per_hour(const DetectorSettings& s, double residual_sigma_a, double sample_period_s) {
  return 3600.0 / (expected_samples_to_alarm(s, residual_sigma_a, 0.0) * sample_period_s);
}

DetectorSettings tune_detector(const DetectorTuning& t) {
  if (!(t.min_parasitic_current_a > 0) || !(t.sample_period_s > 0) || !(t.false_alarms_per_hour > 0)) {
    throw std::invalid_argument("tune_detector: the fault size, the sample period and the rate must be positive");
  }
  DetectorSettings s;
  s.threshold_a = 0.5 * t.min_parasitic_current_a;
  for (s.consecutive_samples = 1; s.consecutive_samples < 10000; ++s.consecutive_samples) {
    if (expected_false_alarms_per_hour(s, t.residual_sigma_a, t.sample_period_s) <= t.false_alarms_per_hour) break;
  }
  return s;
}

ParasiticLoadDiagnoser::ParasiticLoadDiagnoser(DetectorSettings settings) : settings_(settings) {
  if (settings_.consecutive_samples < 1) throw std::invalid_argument("DetectorSettings: consecutive_samples must be >= 1");
}

DiagnosisSample ParasiticLoadDiagnoser::update(const DiagnosisInput& in) {
  DiagnosisSample out = last_;
  out.time_s = in.time_s;
  out.residual_a = in.battery_current_a - in.motor_current_a;  // r = i* - i_m*
  const bool above = out.residual_a > settings_.threshold_a;
  // A run of samples on the other side of T from the present state: above it
  // while no load is detected (a start), at or below it while one is (an end).
  if (above != out.detected) {
    if (run_length_++ == 0) run_start_s_ = in.time_s;
  } else {
    run_length_ = 0;
  }
  const bool flips = run_length_ >= settings_.consecutive_samples;
  if (flips) run_length_ = 0;

  if (!out.detected && flips) {
    out.detected = true;
    out.episode = static_cast<int>(episodes_.size()) + 1;
    out.detection_time_s = in.time_s;
    out.onset_time_s = run_start_s_;
    out.end_detection_time_s.reset();
    out.end_time_s.reset();
    R_p_median_.clear();
    pending_open_ = 0;
    episodes_.push_back({out.episode, run_start_s_, in.time_s, std::nullopt, std::nullopt, DiagnosisSample::kOpen, 0});
  } else if (out.detected && flips) {
    // The load has gone: the run below T was its end, not noise within it.
    out.detected = false;
    out.end_detection_time_s = in.time_s;
    out.end_time_s = run_start_s_;
    episodes_.back().end_detection_time_s = in.time_s;
    episodes_.back().end_time_s = run_start_s_;
    pending_open_ = 0;
    R_p_median_.clear();
    out.i_p_a = 0;
    out.R_p_ohm = out.R_p_median_ohm = DiagnosisSample::kOpen;
    out.sample_count = 0;
  }

  if (out.detected) {
    out.i_p_a = out.residual_a;  // Eq. 13
    if (above) {
      // Eq. 14, only from a residual above the threshold. Below it the sample
      // waits (pending_open_): it may be the first of the load's end.
      for (; pending_open_ > 0; --pending_open_) R_p_median_.push(DiagnosisSample::kOpen);
      out.R_p_ohm = in.voltage_v / out.i_p_a;
      R_p_median_.push(out.R_p_ohm);
    } else {
      out.R_p_ohm = DiagnosisSample::kOpen;
      ++pending_open_;
    }
    if (!R_p_median_.empty()) out.R_p_median_ohm = R_p_median_.median();  // Eq. 15
    out.sample_count = R_p_median_.size();
    episodes_.back().R_p_median_ohm = out.R_p_median_ohm;
    episodes_.back().sample_count = out.sample_count;
  }
  last_ = out;
  return out;
}

double ParasiticLoadDiagnoser::parasitic_current_a(double voltage_v) const {
  if (!last_.detected || !std::isfinite(last_.R_p_median_ohm)) return 0.0;
  return voltage_v / last_.R_p_median_ohm;
}

void ParasiticLoadDiagnoser::reset() {
  run_length_ = 0;
  run_start_s_ = 0;
  pending_open_ = 0;
  R_p_median_.clear();
  last_ = {};
  episodes_.clear();
}

}  // namespace hilstand
