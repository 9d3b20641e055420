// The predictor under a load that comes and goes: 5 ohm from 200
// to 400 s, then 10 ohm from 550 to 650 s, on the sample plan. Each
// prediction assumes only the load present at its time: 5 ohm during the
// first, none between and after, 10 ohm during the second.

#include <gtest/gtest.h>

#include <cmath>

#include "bench_runs.h"

namespace hilstand {
namespace {

using namespace hilstand::testing;

TEST(PrognoserEpisodes, EachPredictionAssumesOnlyTheLoadPresentAtItsTime) {
  BenchRunSettings b;
  b.steps = {{200, 400, 5.0}, {550, 650, 10.0}};
  const RecordedRun run = simulate_bench_run(sample_b12_current(), {edge_pack(), edge_pack()}, b);
  PrognoserSettings s;
  s.completion.samples = 0;  // the bounds are enough here
  const std::vector<PrognosisReport> reports =
      prognose_run(run, {edge_pack(), edge_pack()}, sample_plan_demand(), s);
  ASSERT_FALSE(reports.empty());
  int with_5 = 0, with_10 = 0, with_none_between = 0;
  double soc_eom_at_390 = NAN, soc_eom_at_420 = NAN;
  for (const PrognosisReport& r : reports) {
    SCOPED_TRACE(::testing::Message() << "prediction at " << r.time_s << " s\n" << table(reports));
    const bool first = r.time_s > 203 && r.time_s < 400, second = r.time_s > 553 && r.time_s < 650;
    const bool none = r.time_s < 200 || (r.time_s > 403 && r.time_s < 550) || r.time_s > 653;
    if (first) {
      ASSERT_TRUE(r.detected);
      EXPECT_NEAR(r.R_p_ohm, 5.0, 0.25);
      ++with_5;
    } else if (second) {
      ASSERT_TRUE(r.detected);
      EXPECT_NEAR(r.R_p_ohm, 10.0, 0.5);  // its own estimate, nothing of the 5 ohm
      ++with_10;
    } else if (none) {
      EXPECT_FALSE(r.detected);
      EXPECT_TRUE(std::isinf(r.R_p_ohm));
      if (r.time_s > 403 && r.time_s < 550) ++with_none_between;
    }
    if (std::abs(r.time_s - 390) < 1e-6) soc_eom_at_390 = r.bounds.soc_at_end.median;
    if (std::abs(r.time_s - 420) < 1e-6) soc_eom_at_420 = r.bounds.soc_at_end.median;
  }
  EXPECT_EQ(with_5, 7);   // 210 ... 390 s
  EXPECT_EQ(with_10, 3);  // 570, 600, 630 s
  EXPECT_EQ(with_none_between, 5);  // 420 ... 540 s
  // With the load gone the predicted SOC at the end of the mission rises by
  // the 5 ohm's share of the rest of the flight (about 8 A for 420 s).
  EXPECT_GT(soc_eom_at_420 - soc_eom_at_390, 0.06);
}

}  // namespace
}  // namespace hilstand
