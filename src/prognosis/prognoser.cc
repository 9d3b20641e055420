#include "prognosis/prognoser.h"

#include <cmath>
#include <stdexcept>
#include <string>
#include <utility>

namespace hilstand {
namespace {

// Sample times are sums of 0.1 s steps in floating point: 30 s may arrive as 29.999999.
constexpr double kTimeSlackS = 1e-6;

PowerDemand with_bounds(const PowerDemand& d, std::optional<double> fraction) {
  if (!fraction) return d;
  if (!(*fraction >= 0 && *fraction < 1)) {
    throw std::invalid_argument("Prognoser: load_bound_fraction must be in [0, 1), got " + std::to_string(*fraction));
  }
  return PowerDemand(d.median_w(), d.dt_s(), *fraction, *fraction);
}

PackEstimatorSettings estimator_settings(const BatteryParams& p, const PrognoserSettings& s) {
  PackEstimatorSettings e = default_pack_settings(p);
  e.initial_soc_std = s.initial_soc_std;
  if (s.voltage_noise_v) e.voltage_noise_v = *s.voltage_noise_v;
  return e;
}

}  // namespace

MissionPredictor::MissionPredictor(PowerDemand demand, PredictorOptions predictor, CompletionOptions completion)
    : demand_(std::move(demand)),
      predictor_(predictor),
      completion_([&] {
        CompletionOptions c = completion;
        if (c.samples == 0) c.samples = 1;  // never run; CompletionEstimator wants a positive count
        c.dt_s = predictor.dt_s;            // the probability and the bounds integrate alike
        c.cutoff_v = predictor.cutoff_v;
        return c;
      }()),
      with_probability_(completion.samples > 0) {}

PrognosisReport MissionPredictor::predict(const PrognoserSnapshot& s) {
  PrognosisReport r;
  r.time_s = s.time_s;
  r.plan_time_s = s.plan_time_s;
  r.detected = s.detected;
  r.R_p_ohm = s.R_p_ohm;
  r.bounds = predictor_.predict(s.plan_time_s, s.packs, demand_, s.R_p_ohm);
  if (with_probability_) {
    r.completion = completion_.estimate(s.plan_time_s, s.packs, demand_, s.R_p_ohm);
    r.probability = r.completion.probability;
  }
  return r;
}

Prognoser::Prognoser(std::vector<BatteryParams> packs, const PowerDemand& demand, PrognoserSettings settings)
    : settings_(std::move(settings)),
      diagnoser_(settings_.detector),
      predictor_(with_bounds(demand, settings_.load_bound_fraction), settings_.predictor, settings_.completion) {
  if (packs.empty()) throw std::invalid_argument("Prognoser: no packs");
  if (!(settings_.prediction_interval_s > 0)) {
    throw std::invalid_argument("Prognoser: prediction_interval_s must be positive, got " +
                                std::to_string(settings_.prediction_interval_s));
  }
  estimators_.reserve(packs.size());
  for (const auto& p : packs) estimators_.emplace_back(p, settings_.initial_soc, estimator_settings(p, settings_));
  out_.packs.resize(packs.size());
}

MissionPredictor Prognoser::make_mission_predictor() const {
  return MissionPredictor(predictor_.demand(), settings_.predictor, settings_.completion);
}

const PrognoserOutput& Prognoser::update(const PrognoserInput& in) {
  if (in.pack_voltage_v.size() != estimators_.size()) {
    throw std::invalid_argument("Prognoser::update: " + std::to_string(in.pack_voltage_v.size()) +
                                " pack voltages for " + std::to_string(estimators_.size()) + " packs");
  }
  out_.time_s = in.time_s;
  double string_voltage_v = 0;
  for (std::size_t k = 0; k < estimators_.size(); ++k) {
    out_.packs[k] = estimators_[k].step(PackSample{in.time_s, in.battery_current_a, in.pack_voltage_v[k]});
    string_voltage_v += in.pack_voltage_v[k];
  }
  // R_p sits across the whole string (paper Fig. 9), so Eq. 14 takes the string voltage.
  out_.diagnosis = diagnoser_.update(DiagnosisInput{in.time_s, in.battery_current_a, in.motor_current_a, string_voltage_v});

  const double plan_time_s = in.time_s - settings_.plan_start_s;
  out_.prediction_due = settings_.predict && plan_time_s >= next_prediction_s_ - kTimeSlackS && plan_time_s >= -kTimeSlackS &&
                        plan_time_s <= demand().end_s() + kTimeSlackS;
  out_.prediction.reset();
  if (out_.prediction_due) {
    const double interval = settings_.prediction_interval_s;
    next_prediction_s_ = (std::floor((plan_time_s + kTimeSlackS) / interval) + 1.0) * interval;
    if (settings_.predict_inline) out_.prediction = predict_now(snapshot());
  }
  return out_;
}

PrognoserSnapshot Prognoser::snapshot() {
  PrognoserSnapshot s;
  s.time_s = out_.time_s;
  s.plan_time_s = std::max(0.0, out_.time_s - settings_.plan_start_s);
  s.packs.reserve(estimators_.size());
  for (std::size_t k = 0; k < estimators_.size(); ++k) {
    const PackEstimate& e = out_.packs[k];
    s.packs.push_back(belief_from_sigma_points(estimators_[k].model(),
                                               std::vector<BatteryState>(e.sigma_points.begin(), e.sigma_points.end()),
                                               std::vector<double>(e.weights_mean.begin(), e.weights_mean.end())));
  }
  s.detected = out_.diagnosis.detected;
  s.R_p_ohm = out_.diagnosis.detected ? out_.diagnosis.R_p_median_ohm : std::numeric_limits<double>::infinity();
  return s;
}

}  // namespace hilstand
