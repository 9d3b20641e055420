// The fit's two uncertainties on data with known truth and correlated noise
// (a slow drift, as model error and sensor drift give): the white-residual
// sigma is a lower bound there; the sandwich sigma with the Newey-West
// correction must cover the truth. And the region the fit keeps to.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>

#include "fit/fit.h"
#include "fit/identify.h"
#include "model/validity.h"
#include "simulated_runs.h"

namespace hilstand::fit {
namespace {

using testing::edge_pack;
using testing::flight_like_current_a;
using testing::ten_hz_times;

// The per-pack case (q_max, R_s) on an 810 s flight-like run at 10 Hz, its
// voltage recorded with AR(1) noise of 5 mV and lag-1 correlation `phi`.
DataSet correlated_run(const BatteryParams& truth, double phi, unsigned seed) {
  const auto t = ten_hz_times(810.0);
  DataSet d = synthetic_data_set("pack", truth, t, flight_like_current_a(t), 1.0, 0.0, 0.02, seed);
  std::mt19937_64 rng(seed * 7919u + 1);
  std::normal_distribution<double> unit(0.0, 1.0);
  const double sd = 0.005;
  double e = sd * unit(rng);
  for (std::size_t k = 0; k < d.voltage_v.size(); ++k) {
    if (k > 0) e = phi * e + std::sqrt(1 - phi * phi) * sd * unit(rng);
    d.voltage_v[k] += e;
  }
  return d;
}

struct Coverage {
  int fits = 0;
  int white_q = 0, white_r = 0, hac_q = 0, hac_r = 0;  // truth within 2 sigma
};

Coverage coverage(int seeds, double phi) {
  const BatteryParams nominal = edge_pack();
  BatteryParams truth = nominal;
  truth.q_max_c *= 0.998;
  truth.R_s_ohm *= 1.15;
  Coverage c;
  for (int s = 0; s < seeds; ++s) {
    const FitResult r = fit({correlated_run(truth, phi, 100u + unsigned(s))}, nominal, FitOptions{});
    if (!r.solver.usable) continue;
    ++c.fits;
    const auto& q = r.params[0];
    const auto& rs = r.params[1];
    const double dq = std::abs(q.fitted - truth.q_max_c), dr = std::abs(rs.fitted - truth.R_s_ohm);
    c.white_q += dq <= 2 * q.sigma;
    c.white_r += dr <= 2 * rs.sigma;
    c.hac_q += dq <= 2 * q.sigma_hac;
    c.hac_r += dr <= 2 * rs.sigma_hac;
  }
  std::printf("%d fits, AR(1) noise phi %.2f: truth within 2 sigma: q_max %d (white sigma %d), R_s %d (white %d)\n",
              c.fits, phi, c.hac_q, c.white_q, c.hac_r, c.white_r);
  return c;
}

// 50 seeded fits: the new sigma covers the truth in at least 90 % of them for
// each parameter under noise correlated over about a second (phi 0.9 at
// 10 Hz); the white one, in far fewer. Under noise correlated over 5 s (phi
// 0.98: about 80 independent pieces in 810 s) the window's estimate is itself
// uncertain and the coverage falls to about 88 %: printed, bounded below.
TEST(Uncertainty, TheSandwichSigmaCoversTheTruthInFiftySeededFitsWithCorrelatedNoise) {
  const Coverage c = coverage(50, 0.9);
  ASSERT_EQ(c.fits, 50);
  EXPECT_GE(c.hac_q, 45);
  EXPECT_GE(c.hac_r, 45);
  EXPECT_LT(c.white_q, 40);  // the lower bound, well below 95 % here
  const Coverage strong = coverage(50, 0.98);
  ASSERT_EQ(strong.fits, 50);
  EXPECT_GE(strong.hac_q, 40);
  EXPECT_GE(strong.hac_r, 40);
  EXPECT_LT(strong.white_q, 25);
}

// Fewer seeds, for every build: the new sigma covers where the white one does not.
TEST(Uncertainty, TheSandwichSigmaIsWiderThanTheWhiteOneUnderCorrelatedNoise) {
  const Coverage c = coverage(10, 0.98);
  ASSERT_EQ(c.fits, 10);
  EXPECT_GE(c.hac_q, 8);
  EXPECT_GE(c.hac_r, 8);
  EXPECT_LT(c.white_q, c.hac_q);
}

// On white noise the two agree: the correction adds nothing where there is
// no correlation to correct for.
TEST(Uncertainty, TheTwoSigmasAgreeOnWhiteNoise) {
  const BatteryParams nominal = edge_pack();
  BatteryParams truth = nominal;
  truth.R_s_ohm *= 1.15;
  const FitResult r = fit({correlated_run(truth, 0.0, 3)}, nominal, FitOptions{});
  ASSERT_TRUE(r.solver.usable);
  EXPECT_LT(std::abs(r.residual_lag1_autocorrelation), 0.1);
  for (const auto& p : r.params) {
    EXPECT_NEAR(p.sigma_hac / p.sigma, 1.0, 0.25) << param_name(p.param);
  }
}

// A pack whose data want a q_max the region does not allow (the open-circuit
// voltage would rise below some SOC, as a fit once wrote for a shipped file):
// the fit stops at the wall, and what it returns is a physical battery.
TEST(FitRegion, AFitThatWouldLeaveThePhysicalRegionStopsInsideIt) {
  const BatteryParams nominal = edge_pack();
  ASSERT_TRUE(region_problems(nominal).empty());
  BatteryParams truth = nominal;
  truth.q_max_c *= 1.03;  // 3 % above: outside (the start has 1 % above C_max)
  ASSERT_FALSE(region_problems(truth).empty());
  ASSERT_FALSE(check_validity(truth).ok());
  const auto t = ten_hz_times(810.0);
  const DataSet d = synthetic_data_set("pack", truth, t, flight_like_current_a(t), 1.0, 0.005, 0.02, 7);
  const FitResult r = fit({d}, nominal, FitOptions{});
  ASSERT_TRUE(r.solver.usable) << r.solver.brief;
  EXPECT_TRUE(r.problems.empty()) << r.problems.front();
  EXPECT_TRUE(region_problems(r.fitted).empty());
  EXPECT_TRUE(check_validity(r.fitted).ok()) << check_validity(r.fitted).message("fitted");
  EXPECT_GT(r.fitted.q_max_c, nominal.q_max_c);  // it moved towards the data, as far as it may
}

// --free all on one short discharge: the analysis flags most parameters; the
// identified fit holds them at the start and fits the rest, each of which is
// then identified.
TEST(Identify, HoldsWhatTheDataDoNotIdentifyAndFitsTheRest) {
  const BatteryParams truth = edge_pack();
  BatteryParams start = truth;
  start.R_s_ohm *= 1.2;
  const auto t = ten_hz_times(300.0);
  const DataSet d = synthetic_data_set("short", truth, t, flight_like_current_a(t), 1.0, 0.005, 0.02, 5);
  FitOptions o;
  o.free = all_params();
  const IdentifiedFit id = fit_identifiable({d}, start, o);
  ASSERT_FALSE(id.held.empty());
  ASSERT_FALSE(id.free.empty());
  EXPECT_EQ(id.free.size() + id.held.size(), kParamCount);
  for (const auto& p : id.result.params) EXPECT_TRUE(p.identifiable) << param_name(p.param) << ": " << p.why;
  for (const auto& h : id.held) {
    EXPECT_EQ(get(id.result.fitted, h.param), get(start, h.param)) << param_name(h.param);
    EXPECT_FALSE(h.why.empty());
  }
  bool rself_held = false, rs_free = false;
  for (const auto& h : id.held) rself_held |= h.param == Param::kRself;
  for (Param p : id.free) rs_free |= p == Param::kRs;
  EXPECT_TRUE(rself_held);  // 1.5 mA beside amperes over 300 s
  EXPECT_TRUE(rs_free);
  EXPECT_NEAR(id.result.fitted.R_s_ohm / truth.R_s_ohm, 1.0, 0.05);
}

}  // namespace
}  // namespace hilstand::fit
