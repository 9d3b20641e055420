#pragma once
// End-of-mission prediction (paper Section 6): every sigma point of every pack's
// state estimate, simulated along the rest of the flight plan under the lower,
// median and upper power demand, plus the estimated parasitic load, to the end
// of the plan or the first pack at the cut-off voltage. Reports the paper's two
// metrics with their bounds and a verdict.

#include <Eigen/Core>
#include <cstddef>
#include <limits>
#include <span>
#include <string_view>
#include <vector>

#include "common/verdict.h"
#include "model/battery_model.h"
#include "prognosis/trajectory_batch.h"

namespace hilstand {

// What the state estimator believes about one pack at the prediction time.
struct PackBelief {
  BatteryModel model{BatteryParams{}};
  BatteryState mean;
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Zero();
  std::vector<BatteryState> sigma_points;  // sigma_points[0] is the mean
  std::vector<double> weights;             // mean weights, one per sigma point
};

// A belief from a symmetric sigma-point set (the UKF's χ_0 = x̄, χ_i = x̄ ± columns
// of a matrix square root). The mean is Σ w_i χ_i; the covariance is
// Σ_{i≥1} w_i (χ_i - x̄)(χ_i - x̄)ᵀ, exact for the scaled UKF because its mean
// and covariance weights differ only at i = 0, where χ_0 - x̄ = 0.
PackBelief belief_from_sigma_points(const BatteryModel& model, std::vector<BatteryState> sigma_points,
                                    std::vector<double> weights);
// A state known exactly: one sigma point, no covariance.
PackBelief exact_belief(const BatteryModel& model, const BatteryState& x);

// How the packs' sigma points are combined into string trajectories. The packs
// are estimated by separate filters, so their joint covariance is block
// diagonal; kOnePackAtATime is then the sigma-point set of the joint state (each
// pack's point i with the other packs at their mean, the centre shared:
// 1 + Σ_k (n_k - 1) trajectories per load case). kPaired runs point i of every
// pack together (n trajectories), as if the packs' errors were fully
// correlated: a wider, pessimistic spread, kept for comparison.
enum class SigmaCombination { kOnePackAtATime, kPaired };

struct PredictorOptions {
  double dt_s = 0.1;       // forward Euler step, as the model and the paper
  // The trajectories' integrator. The batch kernel (trajectory_batch.h)
  // implements forward Euler only, so the predictor refuses any other rather
  // than predict with a method it was not asked for.
  Integrator integrator = Integrator::kEuler;
  double cutoff_v = 17.0;  // per pack (paper Section 6)
  SigmaCombination combination = SigmaCombination::kOnePackAtATime;
};

// `o` when the predictor implements it; otherwise std::invalid_argument
// naming the setting and what it takes.
const PredictorOptions& checked(const PredictorOptions& o);

struct Bounds {
  double min = 0, median = 0, max = 0;
};

struct Prediction {
  double time_s = 0;   // the prediction time t_p
  // SOC at the end of the mission: the lowest pack's SOC at the end of the plan,
  // 0 for a trajectory that reaches the cut-off first (the flight ends there
  // with no usable charge: the paper's "fully depleted prior to the end of the
  // flight plan", Section 7).
  Bounds soc_at_end;
  // The lowest pack's SOC where the trajectory stops: the end of the plan or
  // the cut-off (the charge stranded below 17 V under that load).
  Bounds soc_at_stop;
  // End of discharge (interpolated crossing of the cut-off) or the end of the plan.
  Bounds end_time_s;
  Verdict verdict = Verdict::kSafe;
  std::size_t trajectories = 0;
  std::size_t reached_cutoff = 0;
};

class Predictor {
 public:
  // Throws std::invalid_argument for options it does not implement (checked).
  explicit Predictor(PredictorOptions options = {}) : options_(checked(options)) {}

  // The median of each metric is the median-load trajectory from the mean state
  // (the UKF's centre weight may be negative, so a weighted median of sigma
  // points is not well defined); min and max run over every trajectory.
  // R_p_ohm: the estimated parasitic resistance across the string, infinity if none.
  Prediction predict(double t_p_s, std::span<const PackBelief> packs, const PowerDemand& demand,
                     double R_p_ohm = std::numeric_limits<double>::infinity());

  const PredictorOptions& options() const { return options_; }

 private:
  PredictorOptions options_;
  TrajectoryBatch batch_;  // kept between calls so its buffers are reused
  std::vector<BatteryModel> models_;
};

}  // namespace hilstand
