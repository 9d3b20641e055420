// What the prognoser must show: the paper's qualitative results (its Figs.
// 10-11) on simulated bench runs of the sample plan (bench_runs.h: the shipped
// B1,2 current replayed on two default packs, low noise, R_p switched in at
// 200 s), the prognoser with its defaults (predictions every 30 s, ±30 % load
// bounds, initial SOC 1 ± 0.02).
//
// Which figures these hold to, and why: the SOC-at-end-of-mission bounds
// (roughly 55 % to 10 % at the start) and the outcomes of the four runs
// (nominal, 10 and 5 ohm complete, 1 ohm is cut off), with the model
// README's values for the default pack (src/model/README.md:
// 0.33 nominal, 0.23 at 10 ohm, 0.13 at 5 ohm, 1 ohm at 17 V near 360 s) as
// the centres of the tolerances. Not the paper's initial end-of-discharge
// lower bound of about 700 s: with this pack the +30 % load bound does not
// reach 17 V on the plan, and a pack resistance that made it would cut the
// 1 ohm run off at once instead of near 500 s (the README's note on it), so
// the initial EOD bounds here are the plan's end, 810 s, and a test says so.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "bench_runs.h"

namespace hilstand {
namespace {

using namespace hilstand::testing;

const PrognosisReport& at(const BenchCase& c, double time_s) {
  for (const auto& r : c.reports) {
    if (std::abs(r.time_s - time_s) < 1e-6) return r;
  }
  throw std::out_of_range("no prediction at that time");
}

TEST(MustShow, InitialSocAtEndBoundsAreRoughly55To10Percent) {
  const BenchCase& c = bench_case(0);
  const Prediction& p = at(c, 0).bounds;
  // Upper bound (load -30 %, highest SOC sigma point): the paper's ~55 %.
  EXPECT_GT(p.soc_at_end.max, 0.50) << table(c.reports);
  EXPECT_LT(p.soc_at_end.max, 0.60);
  // Lower bound (+30 %, lowest sigma point; the README gives 0.11 from a known
  // full state, the initial SOC spread of 0.02 lowers it): the paper's ~10 %.
  EXPECT_GT(p.soc_at_end.min, 0.05);
  EXPECT_LT(p.soc_at_end.min, 0.15);
  EXPECT_NEAR(p.soc_at_end.median, 0.33, 0.02);  // the README's nominal
  EXPECT_EQ(p.verdict, Verdict::kSafe);
  // Not the paper's 700 s (see the top of this file): nothing reaches 17 V.
  EXPECT_DOUBLE_EQ(p.end_time_s.min, 810.0);
}

TEST(MustShow, NominalRunStaysSafeAndTheBoundsNarrowToTheOutcome) {
  const BenchCase& c = bench_case(0);
  ASSERT_EQ(c.run.samples.size(), 8101u);  // the run completes the plan
  for (const auto& r : c.reports) {
    EXPECT_EQ(r.bounds.verdict, Verdict::kSafe) << "at " << r.time_s << " s\n" << table(c.reports);
    EXPECT_GE(r.probability, 0.99);
    EXPECT_FALSE(r.detected);
  }
  const Prediction& end = c.reports.back().bounds;
  EXPECT_NEAR(end.soc_at_end.median, 0.33, 0.01);
  EXPECT_LT(end.soc_at_end.max - end.soc_at_end.min, 0.01);
}

TEST(MustShow, TenOhmDipsInConfidenceThenConvergesToSafe) {
  const BenchCase& c = bench_case(10.0);
  ASSERT_EQ(c.run.samples.size(), 8101u);  // the run completes
  const PrognosisReport& before = at(c, 180);
  const PrognosisReport& after = at(c, 210);
  ASSERT_FALSE(before.detected);
  ASSERT_TRUE(after.detected) << table(c.reports);
  EXPECT_NEAR(after.R_p_ohm, 10.0, 0.5);  // 5 %, diagnosis README
  // The dip: the lower SOC-at-end bound falls by more than 5 % SOC once the load is in.
  EXPECT_LT(after.bounds.soc_at_end.min, before.bounds.soc_at_end.min - 0.05) << table(c.reports);
  // Then safe to the end, with the bounds closing on the outcome (README: 0.23).
  for (const auto& r : c.reports) {
    if (r.time_s >= 420) {
      EXPECT_EQ(r.bounds.verdict, Verdict::kSafe) << "at " << r.time_s << " s";
      EXPECT_GE(r.probability, 0.99);
    }
  }
  const Prediction& end = c.reports.back().bounds;
  EXPECT_NEAR(end.soc_at_end.median, 0.23, 0.015);
  EXPECT_LT(end.soc_at_end.max - end.soc_at_end.min, 0.01);
}

TEST(MustShow, FiveOhmDipsToUncertainThenConvergesToSafe) {
  const BenchCase& c = bench_case(5.0);
  ASSERT_EQ(c.run.samples.size(), 8101u);  // the run completes
  const PrognosisReport& after = at(c, 210);
  ASSERT_TRUE(after.detected) << table(c.reports);
  EXPECT_NEAR(after.R_p_ohm, 5.0, 0.25);
  // The dip: the +30 % bound now reaches 17 V before the end (the README: its
  // +30 % bound reaches 17 V), so the verdict leaves safe and the probability drops.
  EXPECT_EQ(after.bounds.verdict, Verdict::kUncertain) << table(c.reports);
  EXPECT_LT(after.bounds.end_time_s.min, 810.0);
  EXPECT_LT(after.probability, 0.99);
  EXPECT_GT(after.probability, 0.5);  // the median still completes
  // Then safe from some time before the last quarter of the plan to the end.
  double safe_from_s = 1e9;
  for (auto it = c.reports.rbegin(); it != c.reports.rend() && it->bounds.verdict == Verdict::kSafe; ++it) {
    safe_from_s = it->time_s;
  }
  EXPECT_LE(safe_from_s, 600.0) << table(c.reports);
  EXPECT_GT(safe_from_s, 210.0);
  const Prediction& end = c.reports.back().bounds;
  EXPECT_NEAR(end.soc_at_end.median, 0.13, 0.015);
  EXPECT_GE(c.reports.back().probability, 0.99);
}

TEST(MustShow, OneOhmConvergesToUnsafeWellBeforeTheCutoff) {
  const BenchCase& c = bench_case(1.0);
  // The simulated stand stops when a pack's true voltage reaches 17 V (the
  // cycler replays the nominal current, so later than the README's 360 s).
  const double cutoff_s = c.run.samples.back().time_s;
  ASSERT_GT(cutoff_s, 350.0) << table(c.reports);
  ASSERT_LT(cutoff_s, 400.0);
  const PrognosisReport& first = at(c, 210);
  EXPECT_EQ(first.bounds.verdict, Verdict::kUnsafe) << table(c.reports);
  EXPECT_LE(first.probability, 0.01);
  EXPECT_LT(first.time_s, cutoff_s - 120.0);  // "well before": two minutes of warning at least
  // The actual cut-off lies inside the predicted end-of-discharge bounds.
  EXPECT_LT(first.bounds.end_time_s.min, cutoff_s);
  EXPECT_GT(first.bounds.end_time_s.max, cutoff_s);
  EXPECT_NEAR(first.bounds.end_time_s.median, 362.0, 20.0);  // the README: ~360 s under the power demand
  for (const auto& r : c.reports) {
    if (r.time_s >= 210) {
      EXPECT_EQ(r.bounds.verdict, Verdict::kUnsafe) << "at " << r.time_s << " s";
    }
  }
}

}  // namespace
}  // namespace hilstand
