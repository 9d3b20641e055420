#include "prognosis/predictor.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

namespace hilstand {

PackBelief belief_from_sigma_points(const BatteryModel& model, std::vector<BatteryState> sigma_points,
                                    std::vector<double> weights) {
  if (sigma_points.empty() || sigma_points.size() != weights.size()) {
    throw std::invalid_argument("belief_from_sigma_points: need one weight per sigma point, and at least one point");
  }
  PackBelief b{model, BatteryState(), Eigen::Matrix3d::Zero(), std::move(sigma_points), std::move(weights)};
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < b.sigma_points.size(); ++i) mean += b.weights[i] * b.sigma_points[i];
  b.mean = mean;
  for (std::size_t i = 1; i < b.sigma_points.size(); ++i) {
    const Eigen::Vector3d d = b.sigma_points[i] - mean;
    b.covariance += b.weights[i] * d * d.transpose();
  }
  return b;
}

const PredictorOptions& checked(const PredictorOptions& o) {
  if (o.integrator != Integrator::kEuler) {
    throw std::invalid_argument(
        "the predictor integrates its trajectories with forward Euler only (as the model and the paper): Runge-Kutta "
        "is the simulator's and the estimator's option, not the predictor's");
  }
  if (!(o.dt_s > 0 && o.dt_s <= 10)) {
    throw std::invalid_argument("the predictor's step dt_s must be a time in (0, 10] s (0.1 s: one sample)");
  }
  if (!(o.cutoff_v > 0 && std::isfinite(o.cutoff_v))) {
    throw std::invalid_argument("the predictor's cut-off must be a positive voltage per pack");
  }
  if (o.combination != SigmaCombination::kOnePackAtATime && o.combination != SigmaCombination::kPaired) {
    throw std::invalid_argument("the predictor combines sigma points one pack at a time or paired, nothing else");
  }
  return o;
}

PackBelief exact_belief(const BatteryModel& model, const BatteryState& x) {
  return PackBelief{model, x, Eigen::Matrix3d::Zero(), {x}, {1.0}};
}

Prediction Predictor::predict(double t_p_s, std::span<const PackBelief> packs, const PowerDemand& demand,
                              double R_p_ohm) {
  if (packs.empty()) throw std::invalid_argument("Predictor::predict: no packs");
  const std::size_t K = packs.size();

  // Each combination is one sigma-point index per pack (-1: the pack's mean).
  std::vector<std::vector<long>> combos;
  combos.emplace_back(K, -1);  // combination 0: every pack at its mean
  if (options_.combination == SigmaCombination::kOnePackAtATime) {
    for (std::size_t k = 0; k < K; ++k) {
      for (std::size_t i = 1; i < packs[k].sigma_points.size(); ++i) {
        std::vector<long> c(K, -1);
        c[k] = static_cast<long>(i);
        combos.push_back(std::move(c));
      }
    }
  } else {
    const std::size_t n = packs[0].sigma_points.size();
    for (const auto& p : packs) {
      if (p.sigma_points.size() != n) {
        throw std::invalid_argument("Predictor: paired sigma points need the same count for every pack (got " +
                                    std::to_string(n) + " and " + std::to_string(p.sigma_points.size()) + ")");
      }
    }
    for (std::size_t i = 1; i < n; ++i) combos.emplace_back(K, static_cast<long>(i));
  }

  const double factors[3] = {demand.scale(DemandCase::kLower), 1.0, demand.scale(DemandCase::kUpper)};
  models_.clear();
  for (const auto& p : packs) models_.push_back(p.model);
  batch_.reset(models_, combos.size() * 3);
  for (std::size_t c = 0; c < combos.size(); ++c) {
    for (std::size_t l = 0; l < 3; ++l) {
      const std::size_t tr = 3 * c + l;
      for (std::size_t k = 0; k < K; ++k) {
        const long i = combos[c][k];
        batch_.set_state(tr, k, i < 0 ? packs[k].mean : packs[k].sigma_points[static_cast<std::size_t>(i)]);
      }
      batch_.set_load_factor(tr, factors[l]);
    }
  }
  const auto& out = batch_.run(t_p_s, demand, R_p_ohm, BatchOptions{options_.dt_s, options_.cutoff_v});

  Prediction pr;
  pr.time_s = t_p_s;
  pr.trajectories = out.size();
  auto soc_at_end = [](const TrajectoryOutcome& o) { return o.reached_cutoff ? 0.0 : o.soc_at_stop; };
  const TrajectoryOutcome& median = out[1];  // mean state, median load
  pr.soc_at_end = {soc_at_end(median), soc_at_end(median), soc_at_end(median)};
  pr.soc_at_stop = {median.soc_at_stop, median.soc_at_stop, median.soc_at_stop};
  pr.end_time_s = {median.end_time_s, median.end_time_s, median.end_time_s};
  for (const auto& o : out) {
    pr.soc_at_end.min = std::min(pr.soc_at_end.min, soc_at_end(o));
    pr.soc_at_end.max = std::max(pr.soc_at_end.max, soc_at_end(o));
    pr.soc_at_stop.min = std::min(pr.soc_at_stop.min, o.soc_at_stop);
    pr.soc_at_stop.max = std::max(pr.soc_at_stop.max, o.soc_at_stop);
    pr.end_time_s.min = std::min(pr.end_time_s.min, o.end_time_s);
    pr.end_time_s.max = std::max(pr.end_time_s.max, o.end_time_s);
    if (o.reached_cutoff) ++pr.reached_cutoff;
  }
  pr.verdict = pr.reached_cutoff == 0                ? Verdict::kSafe
               : pr.reached_cutoff == pr.trajectories ? Verdict::kUnsafe
                                                      : Verdict::kUncertain;
  return pr;
}

}  // namespace hilstand
