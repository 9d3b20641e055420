#include "diagnosis/parasitic_load.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace hilstand {
namespace {

DiagnosisInput sample(double t_s, double residual_a, double voltage_v = 38.0) {
  return {t_s, 20.0 + residual_a, 20.0, voltage_v};
}

TEST(ParasiticLoadDiagnoser, FiresOnlyAfterNConsecutiveExceedances) {
  ParasiticLoadDiagnoser d({1.0, 3});
  EXPECT_FALSE(d.update(sample(0.0, 2.0)).detected);
  EXPECT_FALSE(d.update(sample(0.1, 2.0)).detected);
  EXPECT_FALSE(d.update(sample(0.2, 0.5)).detected);  // the run breaks
  EXPECT_FALSE(d.update(sample(0.3, 2.0)).detected);
  EXPECT_FALSE(d.update(sample(0.4, 2.0)).detected);
  const DiagnosisSample s = d.update(sample(0.5, 3.8));
  ASSERT_TRUE(s.detected);
  EXPECT_DOUBLE_EQ(*s.detection_time_s, 0.5);
  EXPECT_DOUBLE_EQ(*s.onset_time_s, 0.3);
  EXPECT_DOUBLE_EQ(s.i_p_a, 3.8);               // Eq. 13
  EXPECT_DOUBLE_EQ(s.R_p_ohm, 38.0 / 3.8);      // Eq. 14
  EXPECT_DOUBLE_EQ(s.R_p_median_ohm, 10.0);     // Eq. 15 over one value
  EXPECT_EQ(s.sample_count, 1u);
}

TEST(ParasiticLoadDiagnoser, BeforeDetectionReportsNoParasiticLoad) {
  ParasiticLoadDiagnoser d;
  const DiagnosisSample s = d.update(sample(0.0, 0.3));
  EXPECT_FALSE(s.detected);
  EXPECT_FALSE(s.detection_time_s.has_value());
  EXPECT_NEAR(s.residual_a, 0.3, 1e-12);
  EXPECT_EQ(s.i_p_a, 0.0);
  EXPECT_EQ(s.R_p_median_ohm, DiagnosisSample::kOpen);
  EXPECT_EQ(d.parasitic_current_a(38.0), 0.0);
}

TEST(ParasiticLoadDiagnoser, TakesTheMedianOfTheEpisodeAndRanksShortDipsAsOpen) {
  ParasiticLoadDiagnoser d({1.0, 3});
  d.update(sample(0.0, 4.0, 40.0));
  d.update(sample(0.1, 4.0, 40.0));
  ASSERT_TRUE(d.update(sample(0.2, 4.0, 40.0)).detected);  // 10 ohm, the first value of the median
  EXPECT_EQ(d.update(sample(0.3, 0.0, 40.0)).R_p_ohm, DiagnosisSample::kOpen);   // below T: no R_p formed
  EXPECT_EQ(d.update(sample(0.4, -1.0, 40.0)).R_p_ohm, DiagnosisSample::kOpen);  // nor -40 ohm
  EXPECT_EQ(d.last().sample_count, 1u);  // the dip waits: it could be the load's end
  d.update(sample(0.5, 5.0, 40.0));  // 8 ohm: the dip was noise, it enters the median as open
  const DiagnosisSample s = d.update(sample(0.6, 8.0, 40.0));  // 5 ohm
  EXPECT_TRUE(s.detected);  // still, though the residual fell back twice
  EXPECT_EQ(s.sample_count, 5u);
  EXPECT_DOUBLE_EQ(s.R_p_median_ohm, 10.0);  // median of {10, inf, inf, 8, 5}
  EXPECT_DOUBLE_EQ(d.parasitic_current_a(40.0), 4.0);
  d.reset();
  EXPECT_FALSE(d.update(sample(0.7, 0.0)).detected);
  EXPECT_TRUE(d.episodes().empty());
}

TEST(ParasiticLoadDiagnoser, EndsAnEpisodeAfterNSamplesBelowTheThresholdAndStartsTheNextWithItsOwnMedian) {
  ParasiticLoadDiagnoser d({1.0, 3});
  for (double t : {0.0, 0.1, 0.2, 0.3}) d.update(sample(t, 4.0, 40.0));  // 10 ohm
  ASSERT_TRUE(d.last().detected);
  EXPECT_EQ(d.last().episode, 1);
  EXPECT_TRUE(d.update(sample(0.4, 0.1, 40.0)).detected);
  EXPECT_TRUE(d.update(sample(0.5, 0.1, 40.0)).detected);
  const DiagnosisSample end = d.update(sample(0.6, 0.1, 40.0));
  EXPECT_FALSE(end.detected);
  EXPECT_DOUBLE_EQ(*end.end_detection_time_s, 0.6);
  EXPECT_DOUBLE_EQ(*end.end_time_s, 0.4);
  EXPECT_EQ(end.R_p_median_ohm, DiagnosisSample::kOpen);
  EXPECT_EQ(end.i_p_a, 0.0);
  EXPECT_EQ(d.parasitic_current_a(40.0), 0.0);
  ASSERT_EQ(d.episodes().size(), 1u);
  EXPECT_DOUBLE_EQ(d.episodes()[0].R_p_median_ohm, 10.0);  // the three samples of the end are not in it
  EXPECT_EQ(d.episodes()[0].sample_count, 2u);
  // Between loads: nothing, and a short excursion is not a load.
  EXPECT_FALSE(d.update(sample(0.7, 8.0, 40.0)).detected);
  EXPECT_FALSE(d.update(sample(0.8, 0.0, 40.0)).detected);
  // A second, different load.
  for (double t : {0.9, 1.0, 1.1}) d.update(sample(t, 8.0, 40.0));  // 5 ohm
  const DiagnosisSample second = d.last();
  ASSERT_TRUE(second.detected);
  EXPECT_EQ(second.episode, 2);
  EXPECT_DOUBLE_EQ(*second.onset_time_s, 0.9);
  EXPECT_FALSE(second.end_detection_time_s.has_value());
  EXPECT_DOUBLE_EQ(second.R_p_median_ohm, 5.0);  // its own median, nothing of the 10 ohm
  EXPECT_EQ(second.sample_count, 1u);
  ASSERT_EQ(d.episodes().size(), 2u);
  EXPECT_FALSE(d.episodes()[1].end_time_s.has_value());
}

TEST(DetectorTuning, DefaultsAreTheTunedValuesForOneAmpOfSensorNoise) {
  DetectorTuning t;
  t.residual_sigma_a = std::sqrt(2.0) * 1.0;
  t.min_parasitic_current_a = 34.0 / 10.0;  // 10 ohm at the 2 x 17 V cut-off
  t.sample_period_s = 0.1;
  t.false_alarms_per_hour = 1e-3;
  const DetectorSettings tuned = tune_detector(t);
  const DetectorSettings defaults;
  EXPECT_DOUBLE_EQ(tuned.threshold_a, defaults.threshold_a);
  EXPECT_EQ(tuned.consecutive_samples, defaults.consecutive_samples);
  EXPECT_LE(expected_false_alarms_per_hour(defaults, t.residual_sigma_a, 0.1), 1e-3);
  // and one sample fewer would not do
  EXPECT_GT(expected_false_alarms_per_hour({defaults.threshold_a, defaults.consecutive_samples - 1},
                                           t.residual_sigma_a, 0.1), 1e-3);
}

// The tuning rests on the formula for the mean time to the first run of n
// exceedances; check it against the detector itself on white noise, with a
// setting loose enough that alarms are frequent enough to count.
TEST(DetectorTuning, PredictedFalseAlarmRateMatchesTheDetectorOnWhiteNoise) {
  const double sigma_a = 1.0;
  const DetectorSettings loose{1.0, 3};  // q = 0.159: one alarm in about 300 samples
  std::mt19937_64 rng(7);
  std::normal_distribution<double> noise(0.0, sigma_a);
  ParasiticLoadDiagnoser d(loose);
  const int samples = 1'000'000;
  int alarms = 0;
  for (int k = 0; k < samples; ++k) {
    if (d.update({k * 0.1, 20.0 + noise(rng), 20.0, 38.0}).detected) {
      ++alarms;
      d.reset();
    }
  }
  const double expected = samples / expected_samples_to_alarm(loose, sigma_a, 0.0);
  EXPECT_NEAR(alarms, expected, 4.0 * std::sqrt(expected)) << "expected " << expected;
}

TEST(DetectorTuning, ExpectedDelayShrinksWithTheFault) {
  const DetectorSettings s;
  EXPECT_LT(expected_samples_to_alarm(s, 1.41, 36.0), expected_samples_to_alarm(s, 1.41, 3.6));
  EXPECT_DOUBLE_EQ(expected_samples_to_alarm(s, 0.0, 3.6), s.consecutive_samples);
  EXPECT_TRUE(std::isinf(expected_samples_to_alarm(s, 0.0, 0.0)));
}

}  // namespace
}  // namespace hilstand
