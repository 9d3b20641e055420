#include "prognosis/completion_probability.h"

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "prognosis_fixtures.h"

namespace hilstand {
namespace {

using namespace hilstand::testing;

std::vector<PackBelief> packs_at(double soc, double soc_std) {
  const BatteryString s({edge_pack(), edge_pack()}, soc);
  std::vector<PackBelief> b = exact_packs(s);
  for (auto& p : b) {
    const double sq = soc_std * p.model.params().C_max_c;
    p.covariance.diagonal() << sq * sq, 1.0, 1.0;
  }
  return b;
}

// The factor above which the exact state fails the plan, by bisection on single trajectories.
double critical_load_factor(const std::vector<PackBelief>& packs, const PowerDemand& d) {
  TrajectoryBatch batch;
  const std::vector<BatteryModel> models{packs[0].model, packs[1].model};
  double lo = 0.5, hi = 1.5;
  for (int it = 0; it < 40; ++it) {
    const double f = 0.5 * (lo + hi);
    batch.reset(models, 1);
    for (std::size_t k = 0; k < 2; ++k) batch.set_state(0, k, packs[k].mean);
    batch.set_load_factor(0, f);
    (batch.run(0.0, d, kNoParasitic, BatchOptions{})[0].reached_cutoff ? hi : lo) = f;
  }
  return 0.5 * (lo + hi);
}

TEST(CompletionProbability, IsOneWhenEveryBoundCompletesAndZeroWhenNoneDoes) {
  const PowerDemand d = sample_plan_demand();
  CompletionEstimator e(CompletionOptions{.samples = 500});
  EXPECT_DOUBLE_EQ(e.estimate(0.0, packs_at(1.0, 0.002), d).probability, 1.0);
  EXPECT_DOUBLE_EQ(e.estimate(0.0, packs_at(0.3, 0.002), d).probability, 0.0);
}

// With the state known exactly, the mission completes iff f < f*, so the
// estimate must be the load distribution's CDF at f*, to within the sampling.
TEST(CompletionProbability, WithAnExactStateIsTheLoadDistributionAtTheCriticalFactor) {
  const PowerDemand d = sample_plan_demand();
  const std::vector<PackBelief> packs = packs_at(0.85, 0.0);
  const double f_star = critical_load_factor(packs, d);
  ASSERT_GT(f_star, 0.75);
  ASSERT_LT(f_star, 1.25);
  for (LoadDistribution dist : {LoadDistribution::kTruncatedNormal, LoadDistribution::kUniform}) {
    CompletionOptions o;
    o.load = dist;
    CompletionEstimator e(o);
    // CDF at f*: invert load_factor_at_quantile by bisection on u.
    double lo = 0, hi = 1;
    for (int it = 0; it < 50; ++it) {
      const double u = 0.5 * (lo + hi);
      (load_factor_at_quantile(u, d, o) < f_star ? lo : hi) = u;
    }
    // Stratified: one draw per 1/N slice, so the error is at most one sample.
    EXPECT_NEAR(e.estimate(0.0, packs, d).probability, lo, 1.5 / static_cast<double>(o.samples));
  }
  // Uniform on [0.7, 1.3] is exact: (f* - 0.7) / 0.6.
  CompletionOptions u;
  u.load = LoadDistribution::kUniform;
  EXPECT_NEAR(CompletionEstimator(u).estimate(0.0, packs, d).probability, (f_star - 0.7) / 0.6, 1e-3);
}

TEST(CompletionProbability, TruncatedNormalPutsLessWeightOnTheBoundsThanUniform) {
  const PowerDemand d = sample_plan_demand();
  CompletionOptions tn;
  EXPECT_DOUBLE_EQ(load_factor_at_quantile(0.5, d, tn), 1.0);
  EXPECT_NEAR(load_factor_at_quantile(0.0, d, tn), 0.7, 1e-9);
  EXPECT_NEAR(load_factor_at_quantile(1.0, d, tn), 1.3, 1e-9);
  // sigma = 0.15: the 90 % quantile of N(1, 0.15) truncated at +-2 sigma is about 1.18, not uniform's 1.24.
  EXPECT_NEAR(load_factor_at_quantile(0.9, d, tn), 1.18, 0.01);
}

TEST(CompletionProbability, FallsAsTheLoadRises) {
  const PowerDemand base = sample_plan_demand();
  const std::vector<PackBelief> packs = packs_at(0.88, 0.02);
  CompletionEstimator e(CompletionOptions{.samples = 500});  // monotonicity holds for any N
  double previous = 1.1;
  std::vector<double> p;
  for (double scale : {0.9, 0.95, 1.0, 1.05, 1.1}) {
    std::vector<double> w = base.median_w();
    for (double& x : w) x *= scale;
    const PowerDemand d(w, base.dt_s(), base.lower_fraction(), base.upper_fraction());
    p.push_back(e.estimate(0.0, packs, d).probability);
    EXPECT_LE(p.back(), previous) << "scale " << scale;  // common random numbers: exactly monotone
    previous = p.back();
  }
  EXPECT_GT(p.front() - p.back(), 0.2);
}

TEST(CompletionProbability, FallsAsTheParasiticResistanceDrops) {
  const PowerDemand d = sample_plan_demand();
  BatteryString s({edge_pack(), edge_pack()});
  fly(s, d, 200.0);
  std::vector<PackBelief> packs = exact_packs(s);
  for (auto& p : packs) p.covariance.diagonal() << std::pow(0.02 * p.model.params().C_max_c, 2), 1.0, 1.0;
  CompletionEstimator e(CompletionOptions{.samples = 500});
  std::vector<double> p;
  for (double R_p_ohm : {kNoParasitic, 20.0, 10.0, 7.0, 5.0, 3.0, 1.0}) {
    p.push_back(e.estimate(200.0, packs, d, R_p_ohm).probability);
    if (p.size() > 1) {
      EXPECT_LE(p.back(), p[p.size() - 2]) << R_p_ohm << " ohm";
    }
  }
  EXPECT_DOUBLE_EQ(p.front(), 1.0);
  EXPECT_DOUBLE_EQ(p.back(), 0.0);
  EXPECT_LT(p[4], 0.99);  // 5 ohm: the +30 % bound fails (src/model/README.md: nominal SOC at end 0.13)
}

// Spreading the samples over threads changes nothing but the time.
TEST(CompletionProbability, IsTheSameOnAnyNumberOfThreads) {
  const PowerDemand d = sample_plan_demand();
  const std::vector<PackBelief> packs = packs_at(0.77, 0.02);
  CompletionOptions serial;
  serial.threads = 1;
  CompletionOptions spread;
  spread.threads = 4;
  const CompletionEstimate a = CompletionEstimator(serial).estimate(0.0, packs, d);
  const CompletionEstimate b = CompletionEstimator(spread).estimate(0.0, packs, d);
  EXPECT_EQ(a.completed, b.completed);
  EXPECT_GT(a.completed, 0u);
  EXPECT_LT(a.completed, a.samples);
}

// The sample-count argument: with N = 2500, different seeds agree to about 1 %
// (binomial bound 1/(2 sqrt N) = 1 %) where the outcome is most uncertain.
TEST(CompletionProbability, IsStableToAboutOnePercentAcrossSeeds) {
  const PowerDemand d = sample_plan_demand();
  const std::vector<PackBelief> packs = packs_at(0.77, 0.02);
  std::vector<double> p;
  for (std::uint64_t seed = 1; seed <= 6; ++seed) {
    CompletionOptions o;
    o.seed = seed;
    p.push_back(CompletionEstimator(o).estimate(0.0, packs, d).probability);
  }
  double mean = 0;
  for (double x : p) mean += x / static_cast<double>(p.size());
  double var = 0;
  for (double x : p) var += (x - mean) * (x - mean) / static_cast<double>(p.size() - 1);
  ASSERT_GT(mean, 0.2);
  ASSERT_LT(mean, 0.8);
  EXPECT_LT(std::sqrt(var), 0.01);
  CompletionOptions o;
  const CompletionEstimate one = CompletionEstimator(o).estimate(0.0, packs, d);
  EXPECT_LE(one.standard_error, 0.01);
  EXPECT_EQ(one.samples, 2500u);
}

}  // namespace
}  // namespace hilstand
