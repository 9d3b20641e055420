#include "estimation/pack_estimator.h"

#include <cmath>

namespace hilstand {
namespace {

PackEstimator::Filter::StateCov initial_covariance(const BatteryParams& p, const PackEstimatorSettings& s) {
  PackEstimator::Filter::StateCov P0 = PackEstimator::Filter::StateCov::Zero();
  const double sd_qb = s.initial_soc_std * p.C_max_c;             // Eq. 4: dq_b = C_max dSOC
  const double sd_qcp = s.initial_rc_voltage_std_v * p.C_cp0_f;   // q_cp = V_cp C_cp
  const double sd_qcs = s.initial_rc_voltage_std_v * p.C_s_f;     // q_cs = V_cs C_s
  P0.diagonal() << sd_qb * sd_qb, sd_qcp * sd_qcp, sd_qcs * sd_qcs;
  return P0;
}

}  // namespace

PackEstimatorSettings default_pack_settings(const BatteryParams& params) {
  const BatteryModel model(params);
  const double V_full_v = model.open_circuit_voltage_v(1.0);
  const double I_1c_a = params.C_max_c / 3600.0;
  PackEstimatorSettings s;
  s.initial_soc_std = 0.25;
  s.initial_rc_voltage_std_v = 0.005 * V_full_v;
  s.current_noise_a = 0.01 * I_1c_a;
  s.soc_random_walk_per_sqrt_s = 1e-4;
  s.rc_voltage_random_walk_v_per_sqrt_s = 2e-4 * V_full_v;
  s.voltage_noise_v = 0.0025 * V_full_v;
  return s;
}

PackEstimator::PackEstimator(const BatteryParams& params, double soc0, const PackEstimatorSettings& settings)
    : model_(params),
      settings_(settings),
      filter_(model_.state_at_soc(soc0), initial_covariance(params, settings), settings.ukf) {}

PackEstimator::Filter::StateCov PackEstimator::process_noise(double dt_s) const {
  const BatteryParams& p = model_.params();
  // A current error e held over the interval moves the states by dt * e * G.
  const Eigen::Vector3d G(-1.0, 1.0, 1.0);
  const double sd_i = settings_.current_noise_a * dt_s;
  Filter::StateCov Q = (sd_i * sd_i) * G * G.transpose();
  const double rw_qb = settings_.soc_random_walk_per_sqrt_s * p.C_max_c;
  const double rw_qcp = settings_.rc_voltage_random_walk_v_per_sqrt_s * p.C_cp0_f;
  const double rw_qcs = settings_.rc_voltage_random_walk_v_per_sqrt_s * p.C_s_f;
  Q.diagonal() += dt_s * Eigen::Vector3d(rw_qb * rw_qb, rw_qcp * rw_qcp, rw_qcs * rw_qcs);
  return Q;
}

std::uint32_t PackEstimator::predict_to(double time_s, double current_a) {
  std::uint32_t status = ukf_status::kOk;
  if (std::isfinite(current_a)) {
    last_current_a_ = current_a;
  } else {
    status |= pack_status::kCurrentInvalid;
  }
  if (!started_) {
    started_ = true;
    time_s_ = time_s;
    return status;
  }
  const double dt_s = time_s - time_s_;
  if (!(dt_s >= 0)) return status | pack_status::kTimeNotIncreasing;
  time_s_ = time_s;
  if (dt_s == 0) return status;
  const int substeps = std::max(1, static_cast<int>(std::ceil(dt_s / settings_.max_substep_s - 1e-9)));
  const double h_s = dt_s / substeps;
  const double i_a = last_current_a_;
  const auto f = [this, substeps, h_s, i_a](const Filter::State& x) {
    BatteryState q(x);
    for (int k = 0; k < substeps; ++k) q = model_.step(q, i_a, h_s, settings_.integrator);
    return Filter::State(q);
  };
  return status | filter_.predict(f, process_noise(dt_s));
}

PackEstimator::Filter::Proposal PackEstimator::propose(double voltage_v) {
  measured_v_ = voltage_v;
  const auto h = [this](const Filter::State& x) {
    return Filter::Measurement(model_.voltage_v(BatteryState(x)));
  };
  const double R = settings_.voltage_noise_v * settings_.voltage_noise_v;
  return filter_.propose_update(h, Filter::Measurement(voltage_v), Filter::MeasurementCov(R));
}

PackEstimate PackEstimator::snapshot() {
  PackEstimate e;
  e.time_s = time_s_;
  e.current_a = last_current_a_;
  e.voltage_v = measured_v_;
  e.mean = BatteryState(filter_.x());
  e.soc = model_.soc(e.mean);
  e.counters = filter_.counters();
  const Filter::SigmaPoints X = filter_.sigma_points(&e.status);
  e.covariance = filter_.P();
  e.soc_std = std::sqrt(std::max(0.0, e.covariance(0, 0))) / model_.params().C_max_c;
  for (int i = 0; i < Filter::kSigmaPoints; ++i) {
    const auto k = static_cast<std::size_t>(i);
    e.sigma_points[k] = BatteryState(X.col(i));
    e.weights_mean[k] = filter_.mean_weights()(i);
    e.weights_cov[k] = filter_.covariance_weights()(i);
  }
  return e;
}

PackEstimate PackEstimator::step(const PackSample& s) {
  std::uint32_t status = predict_to(s.time_s, s.current_a);
  Filter::Proposal p = propose(s.voltage_v);
  bool fused = false;
  if (status & pack_status::kTimeNotIncreasing) {
    status |= filter_.reject(p);
  } else {
    fused = p.verdict == UpdateVerdict::kFuse;
    status |= filter_.accept(p);
  }
  PackEstimate e = snapshot();
  e.status |= status;
  e.time_s = s.time_s;
  e.current_a = last_current_a_;
  e.fused = fused;
  e.voltage_est_v = p.y_pred(0);
  e.innovation_v = p.innovation(0);
  e.innovation_std_v = std::sqrt(std::max(0.0, p.S(0, 0)));
  e.nis = p.nis;
  e.counters = filter_.counters();
  return e;
}

}  // namespace hilstand
