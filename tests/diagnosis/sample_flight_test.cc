// The diagnoser on simulated bench runs of the paper's sample plan: the shipped
// B1,2 current profile replayed through two default Edge-540T packs, a
// parasitic resistance switched across the string at 200 s, and seeded sensor
// noise at the paper's low level and at a heavier one (its Fig. 8).

#include <gtest/gtest.h>

#include <cmath>

#include "diagnosis/noisy_run.h"
#include "diagnosis/parasitic_load.h"
#include "model/battery_file.h"

namespace hilstand {
namespace {

struct Noise {
  const char* name;
  double current_sigma_a;
  double pack_voltage_sigma_v;
};
constexpr Noise kLow{"low", 0.05, 0.005};
constexpr Noise kHeavy{"heavy", 0.5, 0.05};
constexpr Noise kHeaviest{"1 A", 1.0, 0.05};

class SampleFlight : public ::testing::Test {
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

  struct Outcome {
    std::optional<double> detection_time_s;
    double R_p_median_at_30s_ohm = DiagnosisSample::kOpen;
    double end_s = 0;
  };

  static Outcome run(double R_p_ohm, const Noise& noise, std::uint64_t seed) {
    NoisyRunSettings s;
    s.R_p_ohm = R_p_ohm;
    s.switch_time_s = 200;
    s.current_sigma_a = noise.current_sigma_a;
    s.pack_voltage_sigma_v = noise.pack_voltage_sigma_v;
    s.seed = seed;
    ParasiticLoadDiagnoser d;
    Outcome o;
    for (const NoisyRunSample& x : simulate_noisy_run(*profile_, {*pack_, *pack_}, s)) {
      const DiagnosisSample out = d.update({x.time_s, x.battery_current_a, x.motor_current_a, x.voltage_v});
      o.end_s = x.time_s;
      if (out.detected && !o.detection_time_s) o.detection_time_s = out.detection_time_s;
      if (o.detection_time_s && x.time_s <= *o.detection_time_s + 30.0 + 1e-9) o.R_p_median_at_30s_ohm = out.R_p_median_ohm;
    }
    return o;
  }

  static LoadProfile* profile_;
  static BatteryParams* pack_;
};
LoadProfile* SampleFlight::profile_ = nullptr;
BatteryParams* SampleFlight::pack_ = nullptr;

TEST_F(SampleFlight, DetectsAndSizesEachParasiticLoadAtBothNoiseLevels) {
  for (const Noise& noise : {kLow, kHeavy}) {
    for (double R_p_ohm : {10.0, 5.0, 1.0}) {
      for (std::uint64_t seed : {1u, 2u, 3u}) {
        const Outcome o = run(R_p_ohm, noise, seed);
        SCOPED_TRACE(::testing::Message() << noise.name << " noise, " << R_p_ohm << " ohm, seed " << seed);
        ASSERT_TRUE(o.detection_time_s.has_value());
        EXPECT_GE(*o.detection_time_s, 200.0);  // never before the fault
        EXPECT_LE(*o.detection_time_s, 203.0);  // within a few seconds
        EXPECT_NEAR(o.R_p_median_at_30s_ohm / R_p_ohm, 1.0, 0.05);  // within 5 % after 30 s
      }
    }
  }
}

TEST_F(SampleFlight, NeverFiresOnANominalRunOfTheWholePlan) {
  for (const Noise& noise : {kLow, kHeavy, kHeaviest}) {
    for (std::uint64_t seed = 1; seed <= 5; ++seed) {
      const Outcome o = run(0.0, noise, seed);
      EXPECT_DOUBLE_EQ(o.end_s, 810.0) << noise.name;  // the plan completes
      EXPECT_FALSE(o.detection_time_s.has_value())
          << noise.name << " noise, seed " << seed << ": false alarm at " << *o.detection_time_s << " s";
    }
  }
}

TEST_F(SampleFlight, OneAmpOfNoiseStillDetectsWithinAFewSeconds) {
  // At 1 A per sensor the 10 ohm estimate converges more slowly (paper Fig. 8);
  // detection stays quick, and the median is within 10 % after 30 s.
  for (double R_p_ohm : {10.0, 5.0, 1.0}) {
    for (std::uint64_t seed : {1u, 2u, 3u}) {
      const Outcome o = run(R_p_ohm, kHeaviest, seed);
      SCOPED_TRACE(::testing::Message() << R_p_ohm << " ohm, seed " << seed);
      ASSERT_TRUE(o.detection_time_s.has_value());
      EXPECT_GE(*o.detection_time_s, 200.0);
      EXPECT_LE(*o.detection_time_s, 205.0);
      EXPECT_NEAR(o.R_p_median_at_30s_ohm / R_p_ohm, 1.0, 0.10);
    }
  }
}

TEST_F(SampleFlight, OneOhmRunEndsAtTheCutOffAsTheReferenceSays) {
  NoisyRunSettings s;
  s.R_p_ohm = 1.0;
  const auto samples = simulate_noisy_run(*profile_, {*pack_, *pack_}, s);
  // src/model/README.md has a pack at 17 V at about 360 s when the string draws
  // the plan's power (current rising as the voltage sags). The cycler replays
  // the nominal run's current instead, so the sag draws no extra current and
  // the cut-off comes later: 380 s here.
  EXPECT_GT(samples.back().time_s, 360.0);
  EXPECT_LT(samples.back().time_s, 400.0);
}

}  // namespace
}  // namespace hilstand
