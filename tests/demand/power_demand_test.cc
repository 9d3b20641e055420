#include "demand/power_demand.h"

#include <gtest/gtest.h>

#include <cmath>

#include "demand/flight_plan.h"

namespace hilstand {
namespace {

const std::string kSamplePlan = std::string(HILSTAND_SOURCE_DIR) + "/profiles/flightplans/edge540-sample.toml";

class SamplePlan : public ::testing::Test {
 protected:
  FlightPlan plan = load_flight_plan(kSamplePlan);
  PowerDemand b12 = sample_power_demand(plan, BatteryStringId::kB12);
  PowerDemand b34 = sample_power_demand(plan, BatteryStringId::kB34);
};

TEST_F(SamplePlan, LoadsTheAircraftAndTheFiveSegments) {
  EXPECT_NEAR(plan.aircraft.mass_kg, 21.50, 0.005);
  EXPECT_DOUBLE_EQ(plan.aircraft.eta_p, 0.7652);
  EXPECT_DOUBLE_EQ(plan.aircraft.eta_e, 0.85);
  ASSERT_EQ(plan.segments.size(), 5u);
  EXPECT_DOUBLE_EQ(plan.duration_s(), 810.0);
  EXPECT_TRUE(plan.segments[4].airspeed_continued);
  EXPECT_DOUBLE_EQ(plan.segments[4].initial_airspeed_m_s, 22.0);
  EXPECT_NEAR(plan.segments[0].climb_angle_rad, 2.8 * M_PI / 180, 1e-12);
}

// The check values of src/demand/README.md, B1,2 at 10 Hz.
TEST_F(SamplePlan, ReproducesTheReferenceCheckValues) {
  EXPECT_NEAR(b12.power_at_w(30.0), 585, 1.0);
  EXPECT_NEAR(b12.power_at_w(59.95), 1182, 1.0);  // last sample of the climb, t = 59.9 s
  EXPECT_NEAR(b12.power_at_w(100.0), 730, 1.0);
  EXPECT_NEAR(b12.power_at_w(400.0), 1113, 1.0);
  EXPECT_NEAR(b12.power_at_w(600.0), 684, 1.0);
  EXPECT_NEAR(b12.power_at_w(690.0), 392, 1.0);
}

TEST_F(SamplePlan, EnergyOverThePlanIsAbout164Point7Wh) {
  // 164.81 Wh with the clamp at 0; the reference's 164.7 is the unclamped sum
  // (164.73 Wh), the 16 W of negative demand at the end of the landing included.
  EXPECT_NEAR(b12.energy_wh(), 164.7, 0.15);
  double unclamped_j = 0;
  for (std::size_t k = 0; k + 1 < b12.size(); ++k) {
    const FlightCondition c = flight_condition_at(plan, b12.time_s(k));
    unclamped_j += string_share(plan.aircraft, BatteryStringId::kB12) * esc_power_w(plan.aircraft, c) * b12.dt_s();
  }
  EXPECT_NEAR(unclamped_j / 3600.0, 164.73, 0.01);
  EXPECT_GT(b12.energy_wh(), unclamped_j / 3600.0);
}

TEST_F(SamplePlan, SamplesFromZeroToTheEndAtTenHertz) {
  EXPECT_EQ(b12.size(), 8101u);
  EXPECT_DOUBLE_EQ(b12.dt_s(), 0.1);
  EXPECT_NEAR(b12.end_s(), 810.0, 1e-9);
  EXPECT_EQ(b12.index_at(30.0), 300u);
  EXPECT_EQ(b12.index_at(30.04), 300u);
  EXPECT_EQ(b12.index_at(-5.0), 0u);
  EXPECT_EQ(b12.index_at(5000.0), 8100u);
}

TEST_F(SamplePlan, StringsSplitTheEscPowerByLambda) {
  for (double t : {30.0, 100.0, 400.0, 600.0, 690.0}) {
    EXPECT_NEAR(b12.power_at_w(t), 1.37 * b34.power_at_w(t), 1e-9) << t;  // Eq. 10
    const double p_esc = esc_power_w(plan.aircraft, flight_condition_at(plan, t));
    EXPECT_NEAR(b12.power_at_w(t) + b34.power_at_w(t), p_esc, 1e-9) << t;  // Eq. 9
  }
}

TEST_F(SamplePlan, BoundsAreThirtyPercentAroundTheMedian) {
  EXPECT_NEAR(b12.power_at_w(400.0, DemandCase::kLower), 0.7 * 1112.65, 0.5);
  EXPECT_NEAR(b12.power_at_w(400.0, DemandCase::kUpper), 1.3 * 1112.65, 0.5);
  EXPECT_NEAR(b12.energy_wh(DemandCase::kUpper), 1.3 * b12.energy_wh(), 1e-9);
}

TEST_F(SamplePlan, BoundsAreConfigurable) {
  DemandOptions o;
  o.lower_fraction = 0.1;
  o.upper_fraction = 0.5;
  const PowerDemand d = sample_power_demand(plan, BatteryStringId::kB12, o);
  EXPECT_NEAR(d.power_at_w(400.0, DemandCase::kLower), 0.9 * b12.power_at_w(400.0), 1e-9);
  EXPECT_NEAR(d.power_at_w(400.0, DemandCase::kUpper), 1.5 * b12.power_at_w(400.0), 1e-9);
}

TEST_F(SamplePlan, NoNegativeDemandAtTheEndOfTheLanding) {
  // Unclamped, the last seconds of the landing need negative power.
  EXPECT_LT(esc_power_w(plan.aircraft, flight_condition_at(plan, 809.9)), 0.0);
  for (std::size_t k = 0; k < b12.size(); ++k) ASSERT_GE(b12.power_w(k, DemandCase::kLower), 0.0) << k;
  EXPECT_EQ(b12.power_at_w(809.9), 0.0);
}

TEST(Drag, UsesThreeTimesAirspeedBelowFifteenMetresPerSecond) {
  const AircraftParams a = load_flight_plan(kSamplePlan).aircraft;
  EXPECT_DOUBLE_EQ(drag_n(a, 12.0, 0.1), 36.0);
  EXPECT_NEAR(drag_n(a, 15.0, 0.0), 53.9 - 2.4 * 15 + 0.07 * 225, 1e-12);
  EXPECT_NEAR(drag_n(a, 23.0, 0.05), 53.9 - 2.4 * 23 + 0.07 * 529 + 0.56 * 0.05, 1e-12);
}

TEST(FlightCondition, ContinuesAirspeedAndSwitchesSegmentAtBoundaries) {
  const FlightPlan plan = load_flight_plan(kSamplePlan);
  EXPECT_NEAR(flight_condition_at(plan, 59.9).airspeed_m_s, 23.96, 1e-9);
  EXPECT_EQ(flight_condition_at(plan, 60.0).segment, 1u);
  EXPECT_EQ(flight_condition_at(plan, 0.1 * 600).segment, 1u);
  EXPECT_NEAR(flight_condition_at(plan, 810.0).airspeed_m_s, 22 - 0.18 * 120, 1e-9);
}

TEST(BatteryStringId, ParsesCliSpellings) {
  EXPECT_EQ(parse_battery_string_id("b12"), BatteryStringId::kB12);
  EXPECT_EQ(parse_battery_string_id("B34"), BatteryStringId::kB34);
  EXPECT_FALSE(parse_battery_string_id("b56").has_value());
}

}  // namespace
}  // namespace hilstand
