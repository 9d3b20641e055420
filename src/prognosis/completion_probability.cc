#include "prognosis/completion_probability.h"

#include <Eigen/Eigenvalues>
#include <boost/math/special_functions/erf.hpp>
#include <algorithm>
#include <cmath>
#include <random>
#include <stdexcept>
#include <thread>

namespace hilstand {
namespace {

double normal_cdf(double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); }
double normal_quantile(double p) { return -std::sqrt(2.0) * boost::math::erfc_inv(2.0 * p); }

// A square root L of a covariance (L Lᵀ = P) that tolerates a semi-definite P:
// the filter's covariance can be singular in a direction it has pinned down.
Eigen::Matrix3d covariance_root(const Eigen::Matrix3d& P) {
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(0.5 * (P + P.transpose()));
  return eig.eigenvectors() * eig.eigenvalues().cwiseMax(0.0).cwiseSqrt().asDiagonal();
}

}  // namespace

double load_factor_at_quantile(double u, const PowerDemand& demand, const CompletionOptions& options) {
  const double lo = demand.scale(DemandCase::kLower), hi = demand.scale(DemandCase::kUpper);
  if (options.load == LoadDistribution::kUniform || hi <= lo) return lo + u * (hi - lo);
  const double sigma = options.sigma_per_half_width * 0.5 * (hi - lo);
  const double a = normal_cdf((lo - 1.0) / sigma), b = normal_cdf((hi - 1.0) / sigma);
  const double p = std::clamp(a + u * (b - a), 1e-15, 1.0 - 1e-15);
  return std::clamp(1.0 + sigma * normal_quantile(p), lo, hi);
}

CompletionEstimate CompletionEstimator::estimate(double t_p_s, std::span<const PackBelief> packs,
                                                 const PowerDemand& demand, double R_p_ohm) {
  if (packs.empty() || options_.samples == 0) throw std::invalid_argument("CompletionEstimator: no packs or samples");
  const std::size_t N = options_.samples;
  models_.clear();
  for (const auto& p : packs) models_.push_back(p.model);
  batch_.reset(models_, N);

  std::mt19937_64 rng(options_.seed);  // restarted each call: common random numbers over time
  std::normal_distribution<double> z;
  std::uniform_real_distribution<double> u01(0.0, 1.0);
  for (std::size_t k = 0; k < packs.size(); ++k) {
    const Eigen::Matrix3d L = covariance_root(packs[k].covariance);
    for (std::size_t s = 0; s < N; ++s) {
      const Eigen::Vector3d w(z(rng), z(rng), z(rng));
      batch_.set_state(s, k, BatteryState(packs[k].mean + L * w));
    }
  }
  for (std::size_t s = 0; s < N; ++s) {
    const double u = (static_cast<double>(s) + u01(rng)) / static_cast<double>(N);  // stratified
    batch_.set_load_factor(s, load_factor_at_quantile(u, demand, options_));
  }

  const unsigned threads = options_.threads > 0 ? options_.threads : std::max(1u, std::thread::hardware_concurrency());
  const auto& out = batch_.run(t_p_s, demand, R_p_ohm, BatchOptions{options_.dt_s, options_.cutoff_v, threads});
  CompletionEstimate e;
  e.samples = N;
  for (const auto& o : out) e.completed += o.reached_cutoff ? 0 : 1;
  e.probability = static_cast<double>(e.completed) / static_cast<double>(N);
  e.standard_error = std::sqrt(e.probability * (1.0 - e.probability) / static_cast<double>(N));
  return e;
}

}  // namespace hilstand
