#include "demand/current_profile.h"

#include <gtest/gtest.h>

#include <cmath>
#include <sstream>

#include "common/table.h"
#include "demand/flight_plan.h"
#include "model/battery_file.h"
#include "model/battery_string.h"

namespace hilstand {
namespace {

std::string source_path(const std::string& rel) { return std::string(HILSTAND_SOURCE_DIR) + "/" + rel; }

CurrentProfile derive_sample(CurrentProfileOptions options = {}) {
  const FlightPlan plan = load_flight_plan(source_path("profiles/flightplans/edge540-sample.toml"));
  const BatteryParams pack = load_battery_file(source_path("profiles/batteries/edge540-pack.toml")).params;
  return derive_current_profile(sample_power_demand(plan, BatteryStringId::kB12), {pack, pack}, options);
}

// The shipped profile is what `hilstand profile` gives today (profiles/README.md
// has the command); a change to the plan, the pack or the model shows up here.
TEST(CurrentProfile, RegeneratingGivesTheShippedFile) {
  const LoadProfile shipped = load_profile(source_path("profiles/currents/edge540-sample-b12.csv"));
  const CurrentProfile derived = derive_sample();
  ASSERT_EQ(shipped.kind, LoadProfile::Kind::kCurrent);
  ASSERT_EQ(shipped.time_s.size(), derived.profile.time_s.size());
  double worst_a = 0;
  for (std::size_t k = 0; k < shipped.time_s.size(); ++k) {
    ASSERT_NEAR(shipped.time_s[k], derived.profile.time_s[k], 1e-4) << k;
    worst_a = std::max(worst_a, std::abs(shipped.value[k] - derived.profile.value[k]));
  }
  EXPECT_LE(worst_a, 1e-3) << "the shipped CSV is out of date: regenerate it (profiles/README.md)";
}

TEST(CurrentProfile, CurrentIsPowerOverTheModelledStringVoltage) {
  const FlightPlan plan = load_flight_plan(source_path("profiles/flightplans/edge540-sample.toml"));
  const BatteryParams pack = load_battery_file(source_path("profiles/batteries/edge540-pack.toml")).params;
  const PowerDemand demand = sample_power_demand(plan, BatteryStringId::kB12);
  const CurrentProfile derived = derive_current_profile(demand, {pack, pack});
  // Replay the derived current through an independent string: P = i V at every step.
  BatteryString string({pack, pack});
  for (std::size_t k = 0; k + 1 < demand.size(); ++k) {
    ASSERT_NEAR(derived.profile.value[k] * string.voltage_v(), demand.power_w(k), 1e-6) << k;
    string.step(derived.profile.value[k], BatteryString::kOpen, demand.dt_s());
  }
}

TEST(CurrentProfile, SampleFlightLooksLikeTheReferenceAndRealFlights) {
  const CurrentProfile d = derive_sample();
  EXPECT_NEAR(d.charge_ah, 4.3, 0.1);         // reference: about 4.3 Ah near 38 V
  EXPECT_NEAR(d.final_min_soc, 0.33, 0.01);   // src/model/README.md: SOC at end about 0.33
  double sum_a = 0;
  for (std::size_t k = 0; k + 1 < d.profile.value.size(); ++k) sum_a += d.profile.value[k];
  const double mean_a = sum_a / static_cast<double>(d.profile.value.size() - 1);
  EXPECT_GT(mean_a, 17.0);  // NASA Langley's flights: mean motor current 17-21 A
  EXPECT_LT(mean_a, 21.0);
}

TEST(CurrentProfile, UpperBoundDrainsMore) {
  CurrentProfileOptions upper;
  upper.demand_case = DemandCase::kUpper;
  CurrentProfileOptions lower;
  lower.demand_case = DemandCase::kLower;
  EXPECT_NEAR(derive_sample(upper).final_min_soc, 0.11, 0.02);  // src/model/README.md: about 0.11
  EXPECT_NEAR(derive_sample(lower).final_min_soc, 0.55, 0.02);  // and about 0.55
}

TEST(CurrentProfile, CsvRoundTripsThroughTheProfileReader) {
  const CurrentProfile d = derive_sample();
  std::ostringstream csv;
  write_current_profile_csv(csv, d.profile);
  const LoadProfile back = profile_from_table(parse_numeric_table(csv.str(), "derived.csv"));
  EXPECT_EQ(back.time_s.size(), 8101u);
  EXPECT_NEAR(back.value_at(400.0), d.profile.value[4000], 1e-4);
}

}  // namespace
}  // namespace hilstand
