#pragma once
// State-of-charge estimation for one pack (paper Section 3.1): an unscented
// Kalman filter on the battery model, state (q_b, q_cp, q_cs), input the
// measured battery current, measurement the pack's terminal voltage. One
// PackEstimator per pack; the predictor starts from its sigma points.

#include <Eigen/Core>
#include <array>
#include <cstdint>

#include "estimation/ukf.h"
#include "model/battery_model.h"

namespace hilstand {

// Noise and filter settings for one pack, SI units. default_pack_settings()
// derives values from the parameter set (see src/estimation/README.md).
struct PackEstimatorSettings {
  double initial_soc_std = 0.25;         // 1 sigma of the initial SOC guess
  double initial_rc_voltage_std_v = 0;   // 1 sigma of V_cp and V_cs at start
  // White error of each current sample (A). It enters all three states through
  // i_b: Q += sigma^2 dt^2 G G', G = (-1, 1, 1)' (dq/dt of the model in i).
  double current_noise_a = 0;
  // Model error as random walks: SOC (per sqrt(s)), and the RC-pair voltages
  // (V per sqrt(s)); Q += diag((s_soc C_max)^2, (s_rc C_cp0)^2, (s_rc C_s)^2) dt.
  double soc_random_walk_per_sqrt_s = 0;
  double rc_voltage_random_walk_v_per_sqrt_s = 0;
  double voltage_noise_v = 0;            // 1 sigma of the voltage measurement, R = sigma^2
  double max_substep_s = 0.1;            // Euler sub-steps of the process model
  Integrator integrator = Integrator::kEuler;
  UkfSettings ukf;                       // sigma-point scheme, NIS gate, repair
};

// Defaults scaled by the parameter set so one rule serves a cell and a pack:
// V_full = OCV at SOC 1, I_1C = C_max / 1 h. See README.md for the reasons.
PackEstimatorSettings default_pack_settings(const BatteryParams& params);

// One sample as logged: the voltage at time_s and the current that flowed over
// the interval ending at time_s (a logger's convention; the NASA playback data).
struct PackSample {
  double time_s = 0;
  double current_a = 0;
  double voltage_v = 0;
};

// Pack-level status flags, on top of ukf_status.
namespace pack_status {
inline constexpr std::uint32_t kCurrentInvalid = 1u << 16;     // NaN current: the last finite one was used
inline constexpr std::uint32_t kTimeNotIncreasing = 1u << 17;  // sample earlier than the last: not used
}  // namespace pack_status

struct PackEstimate {
  static constexpr int kSigmaPoints = 7;

  double time_s = 0;
  double current_a = 0;       // current used in the prediction
  double voltage_v = 0;       // measured voltage
  double soc = 0;             // Eq. 4 at the mean
  double soc_std = 0;         // sqrt(P_qb) / C_max
  double voltage_est_v = 0;   // predicted voltage before the update: innovation_v = voltage_v - voltage_est_v
  double innovation_v = 0;
  double innovation_std_v = 0;  // sqrt(S)
  double nis = 0;
  bool fused = false;         // false: the measurement was skipped (status says why)
  std::uint32_t status = 0;   // ukf_status | pack_status flags of this step
  UkfCounters counters;       // totals since the start
  BatteryState mean;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  // The posterior's sigma points and weights, for the predictor.
  std::array<BatteryState, kSigmaPoints> sigma_points{};
  std::array<double, kSigmaPoints> weights_mean{};
  std::array<double, kSigmaPoints> weights_cov{};
};

class PackEstimator {
 public:
  using Filter = UnscentedKalmanFilter<BatteryState::kSize, 1>;
  static_assert(Filter::kSigmaPoints == PackEstimate::kSigmaPoints);

  PackEstimator(const BatteryParams& params, double soc0, const PackEstimatorSettings& settings);

  // Predict to s.time_s with s.current_a, propose the voltage update, accept it
  // (or skip it as the NIS gate / NaN check says). No heap allocation.
  PackEstimate step(const PackSample& s);

  // The same step split, for a caller that inspects the innovation first.
  std::uint32_t predict_to(double time_s, double current_a);
  Filter::Proposal propose(double voltage_v);
  std::uint32_t accept(const Filter::Proposal& p) { return filter_.accept(p); }
  std::uint32_t reject(const Filter::Proposal& p) { return filter_.reject(p); }
  // The current estimate with its sigma points (may repair P, flags in status).
  PackEstimate snapshot();

  const BatteryModel& model() const { return model_; }
  const PackEstimatorSettings& settings() const { return settings_; }
  const Filter& filter() const { return filter_; }
  double soc() const { return model_.soc(BatteryState(filter_.x())); }

 private:
  Filter::StateCov process_noise(double dt_s) const;

  BatteryModel model_;
  PackEstimatorSettings settings_;
  Filter filter_;
  bool started_ = false;
  double time_s_ = 0;
  double last_current_a_ = 0;
  double measured_v_ = 0;
};

}  // namespace hilstand
