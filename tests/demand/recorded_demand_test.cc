#include "demand/recorded_demand.h"

#include <gtest/gtest.h>

#include <cmath>

#include "demand/flight_plan.h"
#include "model/battery_file.h"
#include "model/battery_string.h"

namespace hilstand {
namespace {

std::string source_path(const std::string& rel) { return std::string(HILSTAND_SOURCE_DIR) + "/" + rel; }

LoadProfile series(LoadProfile::Kind kind, std::vector<double> t, std::vector<double> v) {
  LoadProfile p;
  p.kind = kind;
  p.time_s = std::move(t);
  p.value = std::move(v);
  return p;
}

TEST(RecordedDemand, APowerProfileIsTheDemandHeldBetweenSamplesWithTheBounds) {
  const PowerDemand d =
      recorded_power_demand(series(LoadProfile::Kind::kPower, {5.0, 6.0, 7.5}, {100, 200, 300}), {}, 1.0, 0.2, 0.3);
  ASSERT_EQ(d.size(), 26u);  // 2.5 s at 0.1 s, from the profile's start
  EXPECT_DOUBLE_EQ(d.power_w(0), 100.0);
  EXPECT_DOUBLE_EQ(d.power_w(9), 100.0);
  EXPECT_DOUBLE_EQ(d.power_w(10), 200.0);
  EXPECT_DOUBLE_EQ(d.power_w(24), 200.0);
  EXPECT_DOUBLE_EQ(d.power_w(25), 300.0);
  EXPECT_DOUBLE_EQ(d.power_w(0, DemandCase::kLower), 80.0);
  EXPECT_DOUBLE_EQ(d.power_w(0, DemandCase::kUpper), 130.0);
  EXPECT_NEAR(d.energy_wh(), (100.0 * 1.0 + 200.0 * 1.5) / 3600.0, 1e-12);
}

TEST(RecordedDemand, ACurrentProfileBecomesThePowerTheModelledStringDraws) {
  const BatteryParams pack = load_battery_file(source_path("profiles/batteries/edge540-pack.toml")).params;
  const PowerDemand d =
      recorded_power_demand(series(LoadProfile::Kind::kCurrent, {0.0, 60.0, 120.0}, {20, -5, 0}), {pack, pack}, 1.0,
                            0.3, 0.3);
  BatteryString s({pack, pack}, 1.0);
  EXPECT_NEAR(d.power_w(0), 20.0 * s.voltage_v(), 1e-9);
  s.step(20, BatteryString::kOpen, 60.0);
  // Regeneration is no demand, as in a plan.
  EXPECT_DOUBLE_EQ(d.power_w(600), 0.0);
  EXPECT_DOUBLE_EQ(d.power_w(1200), 0.0);
  EXPECT_EQ(d.size(), 1201u);
}

// The shipped sample-flight current was derived from the plan's power with the
// same packs (profiles/README.md): read back as a recorded demand it is that
// power again, so a flight log can stand in for its plan.
TEST(RecordedDemand, TheSampleFlightsCurrentGivesBackThePlansPower) {
  const BatteryParams pack = load_battery_file(source_path("profiles/batteries/edge540-pack.toml")).params;
  const LoadProfile current = load_profile(source_path("profiles/currents/edge540-sample-b12.csv"));
  const PowerDemand recorded = recorded_power_demand(current, {pack, pack}, 1.0, 0.3, 0.3);
  const PowerDemand plan =
      sample_power_demand(load_flight_plan(source_path("profiles/flightplans/edge540-sample.toml")), BatteryStringId::kB12);
  ASSERT_EQ(recorded.size(), plan.size());
  EXPECT_NEAR(recorded.energy_wh(), plan.energy_wh(), 0.005 * plan.energy_wh());
  double worst = 0;
  for (std::size_t k = 0; k + 1 < plan.size(); ++k) worst = std::max(worst, std::abs(recorded.power_w(k) - plan.power_w(k)));
  EXPECT_LT(worst, 0.02 * 2000.0) << "worst difference " << worst << " W";
}

TEST(RecordedDemand, ACurrentProfileWithoutPacksIsRefused) {
  EXPECT_THROW(recorded_power_demand(series(LoadProfile::Kind::kCurrent, {0, 1}, {1, 1}), {}, 1.0, 0.3, 0.3),
               std::invalid_argument);
}

}  // namespace
}  // namespace hilstand
