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
  if (!out.detected) {
    if (out.residual_a > settings_.threshold_a) {
      if (run_length_++ == 0) run_start_s_ = in.time_s;
    } else {
      run_length_ = 0;
    }
    if (run_length_ >= settings_.consecutive_samples) {
      out.detected = true;
      out.detection_time_s = in.time_s;
      out.onset_time_s = run_start_s_;
    }
  }
  if (out.detected) {
    out.i_p_a = out.residual_a;  // Eq. 13
    // Eq. 14. A sample with i_p <= 0 sees no parasitic conduction at all: rank
    // it as an open circuit, above every finite value, so the median keeps the
    // order of the conductance i_p / V instead of wrapping to negative ohms.
    out.R_p_ohm = out.i_p_a > 0 ? in.voltage_v / out.i_p_a : DiagnosisSample::kOpen;
    R_p_median_.push(out.R_p_ohm);
    out.R_p_median_ohm = R_p_median_.median();  // Eq. 15
    out.sample_count = R_p_median_.size();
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
  R_p_median_.clear();
  last_ = {};
}

}  // namespace hilstand
