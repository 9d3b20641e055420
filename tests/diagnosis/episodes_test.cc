// Loads that come and go: on the sample flight, 5 ohm across the
// string from 200 to 400 s, then 10 ohm from 550 to 650 s. Each load's start
// and its end are detected within the delays of a single load's start (3 s at
// the low and 0.5 A noise levels, 5 s at 1 A), each has its own R_p estimate
// within 5 % (10 % at 1 A), between them the diagnoser reports no load, and no
// R_p is ever formed from a residual below the detection threshold.

#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "diagnosis/noisy_run.h"
#include "diagnosis/parasitic_load.h"
#include "model/battery_file.h"

namespace hilstand {
namespace {

struct Noise {
  const char* name;
  double current_sigma_a;
  double pack_voltage_sigma_v;
  double delay_bound_s;
  double error_bound;
};
constexpr Noise kLow{"low", 0.05, 0.005, 3.0, 0.05};
constexpr Noise kHeavy{"heavy", 0.5, 0.05, 3.0, 0.05};
constexpr Noise kHeaviest{"1 A", 1.0, 0.05, 5.0, 0.10};

struct Truth {
  double at_s, until_s, R_p_ohm;
};
const std::vector<Truth> kTwoLoads = {{200, 400, 5.0}, {550, 650, 10.0}};

// What a user of the diagnoser sees, sample by sample.
struct Seen {
  double start_detected_s = 0;
  double end_detected_s = -1;       // -1: still present at the end of the run
  double last_R_p_median_ohm = 0;  // the episode's estimate at its last sample
};

class Episodes : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    profile_ = new LoadProfile(
        load_profile(std::string(HILSTAND_SOURCE_DIR) + "/profiles/currents/edge540-sample-b12.csv"));
    pack_ = new BatteryParams(
        load_battery_file(std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/edge540-pack.toml").params);
  }
  static void TearDownTestSuite() {
    delete profile_;
    delete pack_;
  }

  static std::vector<NoisyRunSample> simulate(const std::vector<Truth>& loads, const Noise& noise, std::uint64_t seed) {
    NoisyRunSettings s;
    for (const Truth& t : loads) s.steps.push_back({t.at_s, t.until_s, t.R_p_ohm});
    s.current_sigma_a = noise.current_sigma_a;
    s.pack_voltage_sigma_v = noise.pack_voltage_sigma_v;
    s.seed = seed;
    return simulate_noisy_run(*profile_, {*pack_, *pack_}, s);
  }

  // Feeds the run to `d` and checks, on every sample, the rules that hold
  // whatever the noise: an R_p only from a residual above the threshold, none
  // (and no parasitic current for the predictor) while no load is detected.
  static std::vector<Seen> watch(ParasiticLoadDiagnoser& d, const std::vector<NoisyRunSample>& run) {
    std::vector<Seen> seen;
    bool was_detected = false;
    int R_p_below_threshold = 0, load_when_none = 0;
    for (const NoisyRunSample& x : run) {
      const DiagnosisSample out = d.update({x.time_s, x.battery_current_a, x.motor_current_a, x.voltage_v});
      if (std::isfinite(out.R_p_ohm) && !(out.i_p_a > d.settings().threshold_a)) {
        ADD_FAILURE_AT(__FILE__, __LINE__) << "R_p " << out.R_p_ohm << " ohm formed from a residual of " << out.i_p_a
                                           << " A, below the threshold, at " << x.time_s << " s";
        if (++R_p_below_threshold > 3) break;
      }
      if (std::isfinite(out.R_p_median_ohm)) {
        EXPECT_GT(x.voltage_v / out.R_p_median_ohm, d.settings().threshold_a) << x.time_s << " s";
      }
      if (out.detected && !was_detected) seen.push_back({x.time_s, -1, 0});
      if (!out.detected && was_detected) seen.back().end_detected_s = x.time_s;
      if (out.detected) {
        seen.back().last_R_p_median_ohm = out.R_p_median_ohm;
        EXPECT_NEAR(d.parasitic_current_a(x.voltage_v), x.voltage_v / out.R_p_median_ohm, 1e-9);
      } else if (out.R_p_median_ohm != DiagnosisSample::kOpen || d.parasitic_current_a(x.voltage_v) != 0.0) {
        ADD_FAILURE_AT(__FILE__, __LINE__) << "no load is detected at " << x.time_s << " s, yet the estimate is "
                                           << out.R_p_median_ohm << " ohm and the predictor's load "
                                           << d.parasitic_current_a(x.voltage_v) << " A";
        if (++load_when_none > 3) break;
      }
      was_detected = out.detected;
    }
    return seen;
  }

  static void expect_two_episodes(const Noise& noise, std::uint64_t seed) {
    SCOPED_TRACE(::testing::Message() << noise.name << " noise, seed " << seed);
    const auto run = simulate(kTwoLoads, noise, seed);
    ASSERT_DOUBLE_EQ(run.back().time_s, 810.0);
    ParasiticLoadDiagnoser d;
    const std::vector<Seen> seen = watch(d, run);
    ASSERT_EQ(seen.size(), kTwoLoads.size());
    for (std::size_t k = 0; k < seen.size(); ++k) {
      SCOPED_TRACE(::testing::Message() << "episode " << k + 1);
      const Truth& t = kTwoLoads[k];
      EXPECT_GE(seen[k].start_detected_s, t.at_s);
      EXPECT_LE(seen[k].start_detected_s, t.at_s + noise.delay_bound_s);
      EXPECT_GE(seen[k].end_detected_s, t.until_s);
      EXPECT_LE(seen[k].end_detected_s, t.until_s + noise.delay_bound_s);
      EXPECT_NEAR(seen[k].last_R_p_median_ohm / t.R_p_ohm, 1.0, noise.error_bound);
      // The diagnoser's own record of the episode says the same.
      ASSERT_EQ(d.episodes().size(), seen.size());
      const LoadEpisode& e = d.episodes()[k];
      EXPECT_EQ(e.episode, static_cast<int>(k + 1));
      EXPECT_DOUBLE_EQ(e.detection_time_s, seen[k].start_detected_s);
      // The run that fired may have begun with noise just before the switch.
      const double run_s = 0.1 * d.settings().consecutive_samples;
      EXPECT_GE(e.onset_time_s, t.at_s - run_s);
      ASSERT_TRUE(e.end_detection_time_s && e.end_time_s);
      EXPECT_DOUBLE_EQ(*e.end_detection_time_s, seen[k].end_detected_s);
      EXPECT_GE(*e.end_time_s, t.until_s - run_s);
      EXPECT_DOUBLE_EQ(e.R_p_median_ohm, seen[k].last_R_p_median_ohm);
    }
  }

  static LoadProfile* profile_;
  static BatteryParams* pack_;
};
LoadProfile* Episodes::profile_ = nullptr;
BatteryParams* Episodes::pack_ = nullptr;

TEST_F(Episodes, FiveThenTenOhmAreTwoEpisodesEachDetectedAndSizedAtLowAndHeavyNoise) {
  for (const Noise& noise : {kLow, kHeavy}) {
    for (std::uint64_t seed : {1u, 2u, 3u}) expect_two_episodes(noise, seed);
  }
}

TEST_F(Episodes, OneAmpOfNoiseStillSeparatesTheTwoLoads) {
  for (std::uint64_t seed : {1u, 2u, 3u}) expect_two_episodes(kHeaviest, seed);
}

// The end detector must not split a load that stays: a persistent 10 ohm (the
// smallest load of interest) through the whole plan at 1 A of noise is one
// episode, and its estimate is the single-load diagnoser's.
TEST_F(Episodes, APersistentLoadStaysOneEpisode) {
  for (std::uint64_t seed : {1u, 2u, 3u}) {
    SCOPED_TRACE(::testing::Message() << "seed " << seed);
    const auto run = simulate({{200, 1e9, 10.0}}, kHeaviest, seed);
    ParasiticLoadDiagnoser d;
    const std::vector<Seen> seen = watch(d, run);
    ASSERT_EQ(seen.size(), 1u);
    EXPECT_EQ(seen[0].end_detected_s, -1);
    EXPECT_NEAR(seen[0].last_R_p_median_ohm / 10.0, 1.0, 0.05);
    EXPECT_EQ(d.last().episode, 1);
  }
}

TEST_F(Episodes, TheEndDetectorIsTheStartDetectorMirrored) {
  const DetectorSettings s;
  // A load's end on nominal noise is seen as fast as a load's start on its own mean.
  EXPECT_DOUBLE_EQ(expected_samples_to_end(s, 0.5, 0.0), expected_samples_to_alarm(s, 0.5, 2 * s.threshold_a));
  // A false end within the smallest load is as rare as a false alarm without one.
  EXPECT_DOUBLE_EQ(expected_samples_to_end(s, 1.41, 2 * s.threshold_a), expected_samples_to_alarm(s, 1.41, 0.0));
  EXPECT_DOUBLE_EQ(expected_samples_to_end(s, 0.0, 0.0), s.consecutive_samples);
}

}  // namespace
}  // namespace hilstand
