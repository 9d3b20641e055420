// The prognostic metrics on cases worked by hand (numbers in the comments).

#include "report/metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <string>
#include <vector>

namespace hilstand::report {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

EodPrediction at(double t_s, double eod_s) { return {t_s, eod_s - 5, eod_s, eod_s + 5}; }

// True EOD 100 s. RUL* and predicted RUL at each time:
//   t=0:  100 vs 130 (x1.30, error +30)   t=20: 80 vs 90 (x1.125, +10)
//   t=40: 60 vs 65 (x1.083, +5)           t=60: 40 vs 38 (x0.95, -2)
//   t=80: 20 vs 21 (x1.05, +1)            t=100: at the cut-off, ignored
std::vector<EodPrediction> converging() {
  return {at(0, 130), at(20, 110), at(40, 105), at(60, 98), at(80, 101), at(100, 100)};
}

TEST(EodMetrics, ErrorsAlphaLambdaAndHorizonOnAConvergingRun) {
  const auto preds = converging();
  MetricsOptions o;
  o.alpha = 0.2;
  o.lambda = 0.5;
  o.ph_alpha = 0.1;  // +-10 s around the true EOD of 100 s
  const EodMetrics m = eod_metrics(preds, 100.0, o);
  ASSERT_EQ(m.points.size(), 5u);
  EXPECT_DOUBLE_EQ(m.points[0].error_s, 30);
  EXPECT_DOUBLE_EQ(m.points[3].error_s, -2);
  EXPECT_DOUBLE_EQ(m.points[1].true_rul_s, 80);
  EXPECT_DOUBLE_EQ(m.points[1].predicted_rul_s, 90);
  EXPECT_DOUBLE_EQ(m.points[1].relative_error, 10.0 / 80.0);
  EXPECT_FALSE(m.points[0].in_alpha_cone);  // 1.30 > 1.2
  EXPECT_TRUE(m.points[1].in_alpha_cone);
  EXPECT_FALSE(m.points[0].in_ph_bounds);
  EXPECT_TRUE(m.points[1].in_ph_bounds);  // exactly 10 s off: on the bound counts
  // t_lambda = 0 + 0.5 (100 - 0) = 50: the prediction at 40 s is evaluated, and is in the cone.
  ASSERT_TRUE(m.t_lambda_s);
  EXPECT_DOUBLE_EQ(*m.t_lambda_s, 50);
  EXPECT_DOUBLE_EQ(*m.t_lambda_prediction_s, 40);
  EXPECT_EQ(m.alpha_lambda_ok, true);
  // Within +-10 s from t = 20 s on: PH = 100 - 20.
  ASSERT_TRUE(m.prognostic_horizon_s);
  EXPECT_DOUBLE_EQ(*m.ph_start_s, 20);
  EXPECT_DOUBLE_EQ(*m.prognostic_horizon_s, 80);
  EXPECT_DOUBLE_EQ(m.mean_abs_error_s, (30 + 10 + 5 + 2 + 1) / 5.0);
  EXPECT_EQ(m.beyond_horizon, 0u);
}

TEST(EodMetrics, ALateExcursionShortensTheHorizonAndFailsAlphaLambda) {
  auto preds = converging();
  preds[2] = at(40, 115);  // RUL 75 against 60: x1.25, outside the cone; 15 s off
  MetricsOptions o;
  o.ph_alpha = 0.1;
  const EodMetrics m = eod_metrics(preds, 100.0, o);
  EXPECT_EQ(m.alpha_lambda_ok, false);
  EXPECT_DOUBLE_EQ(*m.ph_start_s, 60);  // must stay within: the excursion at 40 s resets it
  EXPECT_DOUBLE_EQ(*m.prognostic_horizon_s, 40);
}

TEST(EodMetrics, NoCutoffSeenIsNeverAccurateAndUnsortedInputIsSorted) {
  std::vector<EodPrediction> preds = {at(80, 101), {0, kNaN, kNaN, kNaN}, at(40, 130)};
  MetricsOptions o;
  o.ph_alpha = 0.1;
  const EodMetrics m = eod_metrics(preds, 100.0, o);
  ASSERT_EQ(m.points.size(), 3u);
  EXPECT_DOUBLE_EQ(m.points[0].time_s, 0);
  EXPECT_TRUE(std::isnan(m.points[0].error_s));
  EXPECT_FALSE(m.points[0].in_alpha_cone);
  EXPECT_FALSE(m.points[0].bounds_contain_truth);
  EXPECT_EQ(m.beyond_horizon, 1u);
  // t_lambda = 50: the prediction at 40 s (RUL 90 vs 60) is outside the cone.
  EXPECT_EQ(m.alpha_lambda_ok, false);
  EXPECT_DOUBLE_EQ(*m.prognostic_horizon_s, 20);  // only the last one is within 10 s
  EXPECT_DOUBLE_EQ(m.mean_abs_error_s, (1 + 30) / 2.0);
}

TEST(EodMetrics, BoundsContainTheTruthOrNot) {
  const std::vector<EodPrediction> preds = {{0, 90, 95, 99}, {10, 90, 95, kNaN}, {20, 101, 105, 110}};
  const EodMetrics m = eod_metrics(preds, 100.0);
  EXPECT_FALSE(m.points[0].bounds_contain_truth);  // max 99 < 100
  EXPECT_TRUE(m.points[1].bounds_contain_truth);   // open upper bound
  EXPECT_FALSE(m.points[2].bounds_contain_truth);  // min 101 > 100
}

TEST(EodMetrics, EveryPredictionAfterTheCutoffLeavesNothingToScore) {
  const std::vector<EodPrediction> preds = {at(120, 130)};
  const EodMetrics m = eod_metrics(preds, 100.0);
  EXPECT_TRUE(m.points.empty());
  EXPECT_FALSE(m.alpha_lambda_ok);
  EXPECT_FALSE(m.prognostic_horizon_s);
  EXPECT_TRUE(std::isnan(m.mean_abs_error_s));
}

TEST(Verdicts, SafeIsRightWhenCompletedUnsafeWhenNotUncertainIsNeither) {
  EXPECT_EQ(verdict_correct(Verdict::kSafe, true), true);
  EXPECT_EQ(verdict_correct(Verdict::kSafe, false), false);
  EXPECT_EQ(verdict_correct(Verdict::kUnsafe, false), true);
  EXPECT_EQ(verdict_correct(Verdict::kUnsafe, true), false);
  EXPECT_EQ(verdict_correct(Verdict::kUncertain, true), std::nullopt);
  EXPECT_EQ(verdict_correct(Verdict::kUncertain, false), std::nullopt);
  const std::vector<Verdict> v = {Verdict::kSafe,   Verdict::kSafe,   Verdict::kUncertain,
                                  Verdict::kUnsafe, Verdict::kUnsafe, Verdict::kUnsafe};
  const VerdictTally t = tally_verdicts(v, false);
  EXPECT_EQ(t.right, 3u);
  EXPECT_EQ(t.wrong, 2u);
  EXPECT_EQ(t.undecided, 1u);
}

TEST(Calibration, BrierScoreAndReliabilityTable) {
  // (p - o)^2: 0.01 + 0.09 + 0.09 + 0.81 = 1.0 over 4 forecasts = 0.25. NaN is skipped.
  const std::vector<ProbabilityForecast> f = {{0.9, true}, {0.7, true}, {0.3, false}, {0.1, true}, {kNaN, false}};
  const Calibration c = calibration(f, 5);
  EXPECT_EQ(c.count, 4u);
  EXPECT_NEAR(c.brier_score, 0.25, 1e-12);
  ASSERT_EQ(c.bins.size(), 5u);
  EXPECT_DOUBLE_EQ(c.bins[0].lower, 0.0);
  EXPECT_DOUBLE_EQ(c.bins[0].upper, 0.2);
  EXPECT_EQ(c.bins[0].count, 1u);
  EXPECT_DOUBLE_EQ(c.bins[0].mean_probability, 0.1);
  EXPECT_DOUBLE_EQ(c.bins[0].observed_fraction, 1.0);  // a 10 % call that completed
  EXPECT_EQ(c.bins[1].count, 1u);
  EXPECT_DOUBLE_EQ(c.bins[1].observed_fraction, 0.0);
  EXPECT_EQ(c.bins[2].count, 0u);
  EXPECT_TRUE(std::isnan(c.bins[2].mean_probability));
  EXPECT_EQ(c.bins[3].count, 1u);
  EXPECT_EQ(c.bins[4].count, 1u);
}

TEST(Calibration, CertainForecastsAndTheTopEdge) {
  const std::vector<ProbabilityForecast> f = {{1.0, true}, {0.0, false}};
  const Calibration c = calibration(f, 4);
  EXPECT_DOUBLE_EQ(c.brier_score, 0.0);
  EXPECT_EQ(c.bins[3].count, 1u);  // p = 1 falls in the last bin
  EXPECT_EQ(c.bins[0].count, 1u);
  EXPECT_TRUE(std::isnan(calibration(std::vector<ProbabilityForecast>{}).brier_score));
}

}  // namespace
}  // namespace hilstand::report
