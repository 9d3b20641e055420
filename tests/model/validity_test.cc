#include "model/validity.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <limits>

#include "model/battery_file.h"
#include "support/input_error.h"

namespace hilstand {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

std::string source(const std::string& rel) { return std::string(HILSTAND_SOURCE_DIR) + "/" + rel; }

BatteryParams nasa_cell() { return load_battery_file(source("profiles/batteries/nasa-18650-cell.toml")).params; }
BatteryParams edge_pack() { return load_battery_file(source("profiles/batteries/edge540-pack.toml")).params; }
const std::string kFormerB1 = source("tests/model/data/former-lab-stand-B1.toml");

ValidityReport at(const BatteryParams& p, double current_a) {
  ValidityOptions o;
  o.discharge_current_a = current_a;
  return check_validity(p, o);
}

std::string input_error_of_require(const BatteryParams& p, const std::string& file) {
  return testing::input_error_of([&] { require_valid(p, file, {3.25}); });
}

std::vector<ValidityKind> kinds(const ValidityReport& r) {
  std::vector<ValidityKind> k;
  for (const auto& p : r.problems) k.push_back(p.kind);
  return k;
}

TEST(Validity, NasasPublishedCellIsValidOverTheWholeSocRange) {
  const ValidityReport r = at(nasa_cell(), 2.2);
  EXPECT_TRUE(r.ok()) << r.message("nasa-18650-cell.toml");
  ASSERT_TRUE(r.valid_range);
  EXPECT_EQ(r.valid_range->from, 0.0);
  EXPECT_EQ(r.valid_range->to, 1.0);
  EXPECT_DOUBLE_EQ(r.discharge_current_a, 2.2);
}

// Every shipped parameter set, at 1 C and at the 100 A the shipped experiments
// allow (a pack file) or 20 A (a cell file): valid over SOC 0..1.
TEST(Validity, EveryShippedBatteryFileIsValidOverSoc0To1) {
  int files = 0;
  for (const auto& entry : fs::directory_iterator(source("profiles/batteries"))) {
    if (entry.path().extension() != ".toml") continue;
    SCOPED_TRACE(entry.path().string());
    const BatteryFile f = load_battery_file(entry.path().string());
    for (const std::optional<double> current : {std::optional<double>(), std::optional(f.kind == "cell" ? 20.0 : 100.0)}) {
      ValidityOptions o;
      o.discharge_current_a = current;
      const ValidityReport r = check_validity(f.params, o);
      EXPECT_TRUE(r.ok()) << r.message(entry.path().string());
      ASSERT_TRUE(r.valid_range);
      EXPECT_EQ(r.valid_range->from, 0.0);
      EXPECT_EQ(r.valid_range->to, 1.0);
    }
    ++files;
  }
  EXPECT_GE(files, 6);
}

// The file formerly shipped as lab-stand-B1: q_max 475 C above C_max, so the
// open-circuit voltage rises below SOC 0.31 and so does the voltage under load.
TEST(Validity, TheFormerLabStandB1IsRefusedWithTheSocWhereItFails) {
  const ValidityReport r = at(load_battery_file(kFormerB1).params, 3.25);
  EXPECT_THAT(kinds(r), ::testing::ElementsAre(ValidityKind::kOcvNotIncreasing, ValidityKind::kVoltageRisesInDischarge));
  ASSERT_TRUE(r.valid_range);
  EXPECT_NEAR(r.valid_range->from, 0.31, 0.01);
  EXPECT_EQ(r.problems[0].parameter, "q_max");
  ASSERT_TRUE(r.problems[0].soc);
  EXPECT_NEAR(*r.problems[0].soc, 0.31, 0.01);
  ASSERT_TRUE(r.problems[1].soc);
  EXPECT_NEAR(*r.problems[1].soc, 0.31, 0.02);  // the voltage's lowest point, 19.2 V
  const std::string m = input_error_of_require(load_battery_file(kFormerB1).params, "B1.toml");
  EXPECT_THAT(m, HasSubstr("B1.toml: "));
  EXPECT_THAT(m, HasSubstr("C_b at SOC 0.00 is 16.3 F but q_max - C_max = 475 C: the open-circuit voltage rises "
                           "below SOC 0.31"));
  EXPECT_THAT(m, HasSubstr("q_max must lie within 23400..23704.4 C"));
}

TEST(Validity, EachKindIsDetected) {
  {
    BatteryParams p = nasa_cell();
    p.R_s_ohm = std::numeric_limits<double>::quiet_NaN();
    const auto r = check_validity(p);
    EXPECT_THAT(kinds(r), ::testing::ElementsAre(ValidityKind::kNotFinite));
    EXPECT_EQ(r.problems[0].parameter, "R_s");
    EXPECT_FALSE(r.valid_range);
  }
  {
    BatteryParams p = nasa_cell();
    p.C_max_c = 0;
    EXPECT_THAT(kinds(check_validity(p)), ::testing::ElementsAre(ValidityKind::kCapacityNotPositive));
  }
  {
    BatteryParams p = nasa_cell();
    p.C_b0_f = -10;  // C_b < 0 up to SOC 0.005
    const auto r = check_validity(p);
    EXPECT_TRUE(r.has(ValidityKind::kBulkCapacitanceNotPositive));
    ASSERT_TRUE(r.valid_range);
    EXPECT_NEAR(r.valid_range->from, 0.005, 0.0015);
  }
  {
    BatteryParams p = edge_pack();
    p.q_max_c = p.C_max_c - 2340;  // q_b reaches 0 at SOC 0.1
    const auto r = check_validity(p);
    EXPECT_TRUE(r.has(ValidityKind::kOcvNotPositive));
    EXPECT_FALSE(r.has(ValidityKind::kOcvNotIncreasing));
    ASSERT_TRUE(r.problems[0].soc);
    EXPECT_NEAR(*r.problems[0].soc, 0.1, 1e-9);
    EXPECT_NEAR(r.valid_range->from, 0.1, 0.002);
  }
  {
    BatteryParams p = nasa_cell();
    p.R_cp1_ohm = -0.2;  // R_cp = 0.0698 - 0.2 exp(-37.2 SOC): negative below SOC 0.03
    const auto r = check_validity(p);
    EXPECT_TRUE(r.has(ValidityKind::kTimeConstantNotPositive));
    EXPECT_EQ(r.problems[0].parameter, "R_cp0..R_cp2");
  }
  {
    BatteryParams p = nasa_cell();
    p.C_s_f = 0;
    const auto r = check_validity(p);
    EXPECT_THAT(kinds(r), ::testing::Contains(ValidityKind::kTimeConstantNotPositive));
    EXPECT_FALSE(r.valid_range);
  }
  {
    BatteryParams p = nasa_cell();
    p.R_self_ohm = -1;
    EXPECT_THAT(kinds(check_validity(p)), ::testing::Contains(ValidityKind::kSelfDischargeNotPositive));
  }
}

// A polarisation resistance that falls steeply as the pack empties: the
// open-circuit voltage is fine, but at 60 A the I*R_cp drop shrinks faster than
// the open-circuit voltage falls, so the terminal voltage rises. At 0.5 A it
// does not: the check depends on the current the set is used at.
TEST(Validity, AVoltageThatRisesUnderLoadOnlyIsFoundAtTheCurrentThatShowsIt) {
  BatteryParams p = edge_pack();
  p.R_cp1_ohm = 0.001;
  p.R_cp2 = 5;
  const ValidityReport high = at(p, 60);
  EXPECT_THAT(kinds(high), ::testing::ElementsAre(ValidityKind::kVoltageRisesInDischarge));
  EXPECT_EQ(high.problems[0].parameter, "R_cp0..R_cp2, C_cp0..C_cp2");
  ASSERT_TRUE(high.valid_range);
  EXPECT_GT(high.valid_range->from, 0.5);
  EXPECT_TRUE(at(p, 0.5).ok()) << at(p, 0.5).message("");
}

// q_max_bounds and the check agree: just inside valid, just outside not.
TEST(Validity, QMaxBoundsAreWhereTheOpenCircuitVoltageStopsIncreasing) {
  const BatteryParams p = edge_pack();
  const auto b = q_max_bounds(p);
  ASSERT_TRUE(b);
  EXPECT_EQ(b->lower_c, p.C_max_c);
  EXPECT_NEAR(b->upper_c, 23704.4, 0.1);
  for (double q : {b->lower_c + 1, b->upper_c - 1}) {
    BatteryParams inside = p;
    inside.q_max_c = q;
    EXPECT_FALSE(at(inside, 3.25).has(ValidityKind::kOcvNotIncreasing)) << q;
    EXPECT_FALSE(at(inside, 3.25).has(ValidityKind::kOcvNotPositive)) << q;
  }
  BatteryParams above = p;
  above.q_max_c = b->upper_c + 1;
  EXPECT_TRUE(at(above, 3.25).has(ValidityKind::kOcvNotIncreasing));
  BatteryParams below = p;
  below.q_max_c = b->lower_c - 1;
  EXPECT_TRUE(at(below, 3.25).has(ValidityKind::kOcvNotPositive));
}

TEST(Validity, TheLargestDischargeCurrentOfASeriesOrAProfile) {
  EXPECT_EQ(largest_discharge_current_a({-5, 3, std::nan(""), 7.5, 1}), 7.5);
  EXPECT_FALSE(largest_discharge_current_a({-5, 0}));
  LoadProfile power;
  power.kind = LoadProfile::Kind::kPower;
  power.time_s = {0, 1};
  power.value = {100, 200};
  const BatteryParams p = edge_pack();
  const auto i = largest_discharge_current_a(power, p);
  ASSERT_TRUE(i);
  // 200 W over the lowest open-circuit voltage above SOC 0.1 (18.2 V there).
  EXPECT_NEAR(*i, 200 / BatteryModel(p).open_circuit_voltage_v(0.1), 1e-9);
}

}  // namespace
}  // namespace hilstand
