#include "prognosis/prognoser.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <stdexcept>
#include <vector>

#include "bench_runs.h"
#include "prognosis_fixtures.h"

namespace hilstand {
namespace {

using namespace hilstand::testing;

PrognoserInput input(const RecordedSample& s) {
  return {s.time_s, s.battery_current_a, s.motor_current_a, s.pack_voltage_v};
}

// ---- The online part: schedule, outputs, snapshot ----

TEST(Prognoser, PredictsAtEveryIntervalFromThePlanStartToItsEnd) {
  const BenchCase& c = bench_case(0);
  ASSERT_EQ(c.reports.size(), 28u) << table(c.reports);  // 0, 30, ..., 810 s
  for (std::size_t k = 0; k < c.reports.size(); ++k) {
    EXPECT_NEAR(c.reports[k].time_s, 30.0 * static_cast<double>(k), 1e-6);
    EXPECT_NEAR(c.reports[k].plan_time_s, 30.0 * static_cast<double>(k), 1e-6);
  }
}

TEST(Prognoser, IntervalIsConfigurableAndInlinePredictionCanBeTurnedOff) {
  PrognoserSettings s;
  s.prediction_interval_s = 45;
  s.predict_inline = false;
  Prognoser p({edge_pack(), edge_pack()}, sample_plan_demand(), s);
  const RecordedRun& run = bench_case(0).run;
  std::vector<double> due;
  for (std::size_t k = 0; k < 1000; ++k) {
    const PrognoserOutput& out = p.update(input(run.samples[k]));
    EXPECT_FALSE(out.prediction.has_value());
    if (out.prediction_due) due.push_back(out.time_s);
  }
  ASSERT_EQ(due.size(), 3u);  // 0, 45, 90 s within the first 100 s
  EXPECT_NEAR(due[1], 45.0, 1e-6);
  EXPECT_NEAR(due[2], 90.0, 1e-6);
}

TEST(Prognoser, EveryOutputCarriesEachPacksEstimateAndTheDiagnosis) {
  Prognoser p({edge_pack(), edge_pack()}, sample_plan_demand());
  const RecordedRun& run = bench_case(5.0).run;
  for (std::size_t k = 0; k < 2200; ++k) {
    const PrognoserOutput& out = p.update(input(run.samples[k]));
    ASSERT_EQ(out.packs.size(), 2u);
    EXPECT_DOUBLE_EQ(out.packs[0].time_s, run.samples[k].time_s);
    EXPECT_DOUBLE_EQ(out.diagnosis.time_s, run.samples[k].time_s);
  }
  const PrognoserOutput& out = p.last();
  // At 220 s the 5 ohm load is detected and sized; the SOC estimates follow the truth's ~0.81.
  EXPECT_TRUE(out.diagnosis.detected);
  EXPECT_NEAR(out.diagnosis.R_p_median_ohm, 5.0, 0.25);
  for (const auto& e : out.packs) {
    EXPECT_GT(e.soc, 0.7);
    EXPECT_LT(e.soc, 0.9);
    EXPECT_LT(e.soc_std, 0.02);
  }
}

// predict_now on a snapshot is what a worker thread runs: it must give exactly
// the inline prediction, and the snapshot must not change when the prognoser
// moves on.
TEST(Prognoser, PredictNowOnASnapshotEqualsTheInlinePrediction) {
  PrognoserSettings s;
  s.completion.samples = 200;
  Prognoser inline_p({edge_pack(), edge_pack()}, sample_plan_demand(), s);
  s.predict_inline = false;
  Prognoser deferred({edge_pack(), edge_pack()}, sample_plan_demand(), s);
  MissionPredictor worker = deferred.make_mission_predictor();
  const RecordedRun& run = bench_case(10.0).run;
  std::vector<PrognoserSnapshot> snaps;
  std::vector<PrognosisReport> expected;
  for (std::size_t k = 0; k < 2500; ++k) {
    if (const auto& out = inline_p.update(input(run.samples[k])); out.prediction) expected.push_back(*out.prediction);
    if (deferred.update(input(run.samples[k])).prediction_due) snaps.push_back(deferred.snapshot());
  }
  ASSERT_EQ(snaps.size(), expected.size());
  ASSERT_GE(snaps.size(), 9u);
  for (std::size_t k = 0; k < snaps.size(); ++k) {
    const PrognosisReport r = worker.predict(snaps[k]);  // after the prognoser has moved on
    EXPECT_DOUBLE_EQ(r.time_s, expected[k].time_s);
    EXPECT_DOUBLE_EQ(r.bounds.soc_at_end.min, expected[k].bounds.soc_at_end.min);
    EXPECT_DOUBLE_EQ(r.bounds.soc_at_end.median, expected[k].bounds.soc_at_end.median);
    EXPECT_DOUBLE_EQ(r.bounds.end_time_s.min, expected[k].bounds.end_time_s.min);
    EXPECT_EQ(r.bounds.verdict, expected[k].bounds.verdict);
    EXPECT_DOUBLE_EQ(r.probability, expected[k].probability);
    EXPECT_EQ(r.detected, expected[k].detected);
    EXPECT_DOUBLE_EQ(r.R_p_ohm, expected[k].R_p_ohm);
  }
  // The predictions after 200 s assumed the detected load.
  EXPECT_FALSE(snaps[6].detected);  // 180 s
  EXPECT_TRUE(snaps[7].detected);   // 210 s
  EXPECT_NEAR(snaps[7].R_p_ohm, 10.0, 0.5);
}

TEST(Prognoser, RejectsAWrongNumberOfPackVoltagesAndBadSettings) {
  Prognoser p({edge_pack(), edge_pack()}, sample_plan_demand());
  const std::vector<double> one{20.9};
  EXPECT_THROW(p.update({0.0, 0.0, 0.0, one}), std::invalid_argument);
  PrognoserSettings s;
  s.prediction_interval_s = 0;
  EXPECT_THROW(Prognoser({edge_pack()}, sample_plan_demand(), s), std::invalid_argument);
  s = {};
  s.load_bound_fraction = 1.2;
  EXPECT_THROW(Prognoser({edge_pack()}, sample_plan_demand(), s), std::invalid_argument);
}

TEST(Prognoser, LoadBoundFractionWidensTheBounds) {
  PrognoserSettings narrow, wide;
  narrow.completion.samples = wide.completion.samples = 0;
  narrow.load_bound_fraction = 0.1;
  wide.load_bound_fraction = 0.3;
  Prognoser a({edge_pack(), edge_pack()}, sample_plan_demand(), narrow);
  Prognoser b({edge_pack(), edge_pack()}, sample_plan_demand(), wide);
  const RecordedRun& run = bench_case(0).run;
  const PrognoserOutput& oa = a.update(input(run.samples[0]));
  const PrognoserOutput& ob = b.update(input(run.samples[0]));
  ASSERT_TRUE(oa.prediction && ob.prediction);
  EXPECT_TRUE(std::isnan(oa.prediction->probability));  // samples = 0: none computed
  const Bounds& n = oa.prediction->bounds.soc_at_end;
  const Bounds& w = ob.prediction->bounds.soc_at_end;
  EXPECT_NEAR(n.median, w.median, 1e-12);
  EXPECT_GT(n.min, w.min + 0.1);
  EXPECT_LT(n.max, w.max - 0.1);
}

}  // namespace
}  // namespace hilstand
