#pragma once
// The probability of completing the mission (beyond the paper, which leaves it
// as future work, Section 7): Monte Carlo over the packs' state distribution and
// a distribution of the load between the demand bounds.
//
// - State: each pack's state drawn from the Gaussian N(x̄, P) of its UKF
//   estimate (the sigma points are a deterministic summary of the same
//   Gaussian; sampling it directly covers the space between them). Packs are
//   independent, as their filters are.
// - Load: one scale factor f on the whole remaining median demand, drawn from
//   a normal centred on 1 with σ = half the bound's half-width (so ±30 % is
//   ±2σ), truncated to the bounds. One factor per trajectory, not white noise
//   per sample, because demand errors are systematic over a flight (wind, mass,
//   efficiency): per-sample noise would average out and understate the spread
//   of the energy, which is what decides the outcome. Truncated normal rather
//   than uniform because the bounds are extremes (the paper's measured energy
//   sat well inside them, Fig. 6): uniform would put as much weight at ±30 % as
//   at the median. kUniform is kept to show how much that choice matters.
// - Samples: the estimate is binomial, its standard error √(p(1-p)/N) ≤
//   1/(2√N), so N = 2500 gives at most 1 % (at p = 0.5; 0.6 % at p = 0.9).
//   The load factor is stratified (one draw in each of N equal-probability
//   slices), which can only lower the variance below the binomial bound.
// - Common random numbers: the generator restarts from the seed at every call,
//   so successive prediction times use the same draws and the probability
//   moves only when the belief, the demand or R_p moves.

#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "prognosis/predictor.h"
#include "prognosis/trajectory_batch.h"

namespace hilstand {

enum class LoadDistribution { kTruncatedNormal, kUniform };

struct CompletionOptions {
  std::size_t samples = 2500;
  std::uint64_t seed = 20140701;
  LoadDistribution load = LoadDistribution::kTruncatedNormal;
  double sigma_per_half_width = 0.5;  // σ of f as a fraction of (upper - lower) / 2
  double dt_s = 0.1;
  double cutoff_v = 17.0;
  unsigned threads = 1;  // threads the samples are spread over (BatchOptions::threads); 0: one per core
};

struct CompletionEstimate {
  double probability = 0;     // fraction of samples that reach the end of the plan above the cut-off
  double standard_error = 0;  // binomial, √(p(1-p)/N): an upper bound under the stratification
  std::size_t samples = 0;
  std::size_t completed = 0;
};

class CompletionEstimator {
 public:
  explicit CompletionEstimator(CompletionOptions options = {}) : options_(options) {}

  CompletionEstimate estimate(double t_p_s, std::span<const PackBelief> packs, const PowerDemand& demand,
                              double R_p_ohm = std::numeric_limits<double>::infinity());

  const CompletionOptions& options() const { return options_; }

 private:
  CompletionOptions options_;
  TrajectoryBatch batch_;
  std::vector<BatteryModel> models_;
};

// The load factor at quantile u in [0, 1] under the chosen distribution.
double load_factor_at_quantile(double u, const PowerDemand& demand, const CompletionOptions& options);

}  // namespace hilstand
