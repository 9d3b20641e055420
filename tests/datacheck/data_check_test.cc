// Recorded data checked against the pack: good files (a simulated flight on
// the default pack, NASA's playback cell, the reader's samples) pass; the same
// flight with a column in the wrong unit or the current's sign flipped is
// refused with the kind of finding and the unit or sign that reads it right.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <functional>
#include <iostream>
#include <string>

#include "common/error.h"
#include "data/recording.h"
#include "datacheck/data_check.h"
#include "model/battery_file.h"
#include "model/simulate.h"
#include "support/shared_data.h"

namespace hilstand::datacheck {
namespace {

using ::testing::HasSubstr;

std::string source(const std::string& rel) { return std::string(HILSTAND_SOURCE_DIR) + "/" + rel; }

const BatteryParams& pack() {
  static const BatteryParams p = load_battery_file(source("profiles/batteries/edge540-pack.toml")).params;
  return p;
}
const BatteryParams& cell() {
  static const BatteryParams p = load_battery_file(source("profiles/batteries/nasa-18650-cell.toml")).params;
  return p;
}

struct Row {
  double time_s, current_a, voltage_v;
};

// The sample flight's 10 Hz current on the default pack, from full: the voltage falls to about 19 V, SOC to 0.33.
const std::vector<Row>& flight() {
  static const std::vector<Row> rows = [] {
    data::Recording profile = data::read_recording(source("profiles/currents/edge540-sample-b12.csv"));
    const LoadProfile lp = profile_from_series("flight", LoadProfile::Kind::kCurrent, profile.time_s,
                                               profile.current_a, profile.lines);
    SimulationOptions o;
    o.dt_s = 0.1;
    std::vector<Row> out;
    for (const auto& s : simulate(BatteryModel(pack()), lp, o).samples) out.push_back({s.time_s, s.current_a, s.voltage_v});
    return out;
  }();
  return rows;
}

// The flight as a file with the given header, each row's values transformed.
data::Recording flight_file(const std::string& header, const std::function<Row(Row)>& edit = {},
                            const data::ReadOptions& o = {}) {
  std::string text = header + "\n";
  for (Row r : flight()) {
    if (edit) r = edit(r);
    text += fmt::format("{:.9g},{:.9g},{:.9g}\n", r.time_s, r.current_a, r.voltage_v);
  }
  return data::parse_recording(text, "flight.csv", o);
}

const std::string kHeader = "time_s,current_a,voltage_v";

TEST(DataCheck, TheSimulatedFlightFitsItsPackForEveryUse) {
  const data::Recording r = flight_file(kHeader);
  for (Use use : {Use::kVoltage, Use::kPackVoltages, Use::kProfile}) {
    const auto f = check_recording(r, pack(), use);
    EXPECT_TRUE(f.empty()) << describe(f, "pack");
  }
}

TEST(DataCheck, NasaPlaybackAndTheReaderSamplesFitTheNasaCell) {
  if (const auto nasa = testing::shared_data(testing::kNasaPlayback)) {
    const data::Recording r = data::read_recording(*nasa);
    for (Use use : {Use::kVoltage, Use::kPackVoltages, Use::kProfile}) {
      const auto f = check_recording(r, cell(), use);
      EXPECT_TRUE(f.empty()) << *nasa << ": " << describe(f, "cell");
    }
  } else {
    std::cout << "[ note ] " << testing::absent(testing::kNasaPlayback) << ": the samples only\n";
  }
  for (const std::string file : {"tests/data/samples/arbin.csv", "tests/data/samples/arbin-mits.csv",
                                 "tests/data/samples/bdf-labels.bdf.csv", "tests/data/samples/hilstand-run.csv",
                                 "tests/data/samples/table-milliamps.csv", "tests/data/samples/maccor.txt",
                                 "tests/data/samples/maccor-seconds.txt", "tests/data/samples/nasa-playback-mixed.txt"}) {
    const data::Recording r = data::read_recording(source(file));
    for (Use use : {Use::kVoltage, Use::kPackVoltages, Use::kProfile}) {
      const auto f = check_recording(r, cell(), use);
      EXPECT_TRUE(f.empty()) << file << ": " << describe(f, "cell");
    }
  }
}

struct WrongCase {
  std::string name;
  std::string header;
  std::function<Row(Row)> edit;
  FindingKind kind;
  Fix::What what;
  data::Role role;
  std::string unit;
};

class WrongUnit : public ::testing::TestWithParam<WrongCase> {};

TEST_P(WrongUnit, IsRefusedWithTheUnitOrSignThatReadsItRight) {
  const WrongCase& c = GetParam();
  const data::Recording r = flight_file(c.header, c.edit);
  for (Use use : {Use::kVoltage, Use::kPackVoltages, Use::kProfile}) {
    const auto f = check_recording(r, pack(), use);
    ASSERT_EQ(f.size(), 1u) << describe(f, "pack");
    EXPECT_EQ(f[0].kind, c.kind) << f[0].detail;
    ASSERT_TRUE(f[0].fix.has_value()) << f[0].detail;
    EXPECT_EQ(f[0].fix->what, c.what);
    if (c.what == Fix::What::kUnit) {
      EXPECT_EQ(f[0].fix->role, c.role);
      EXPECT_EQ(f[0].fix->unit, c.unit);
    }
    // The fix, applied, reads a file that fits.
    data::ReadOptions o;
    if (c.what == Fix::What::kUnit) {
      o.columns = data::parse_column_choices(f[0].fix->option.substr(std::string("--columns ").size()));
    } else {
      o.discharge = c.what == Fix::What::kDischargeNegative ? data::DischargeSign::kNegative
                                                             : data::DischargeSign::kPositive;
    }
    const auto fixed = check_recording(flight_file(c.header, c.edit, o), pack(), use);
    EXPECT_TRUE(fixed.empty()) << f[0].fix->option << ": " << describe(fixed, "pack");
  }
}

INSTANTIATE_TEST_SUITE_P(
    DataCheck, WrongUnit,
    ::testing::Values(
        WrongCase{"MillivoltsAsVolts", kHeader, [](Row r) { return Row{r.time_s, r.current_a, 1e3 * r.voltage_v}; },
                  FindingKind::kVoltageRange, Fix::What::kUnit, data::Role::kVoltage, "mV"},
        WrongCase{"VoltsAsMillivolts", "time_s,current_a,voltage_mv", {}, FindingKind::kVoltageRange,
                  Fix::What::kUnit, data::Role::kVoltage, "V"},
        WrongCase{"MilliampsAsAmps", kHeader, [](Row r) { return Row{r.time_s, 1e3 * r.current_a, r.voltage_v}; },
                  FindingKind::kCurrentLimit, Fix::What::kUnit, data::Role::kCurrent, "mA"},
        WrongCase{"AmpsAsMilliamps", "time_s,current_ma,voltage_v", {}, FindingKind::kChargeBalance,
                  Fix::What::kUnit, data::Role::kCurrent, "A"},
        WrongCase{"HoursAsSeconds", kHeader, [](Row r) { return Row{r.time_s / 3600, r.current_a, r.voltage_v}; },
                  FindingKind::kChargeBalance, Fix::What::kUnit, data::Role::kTime, "h"},
        WrongCase{"MinutesAsSeconds", kHeader, [](Row r) { return Row{r.time_s / 60, r.current_a, r.voltage_v}; },
                  FindingKind::kChargeBalance, Fix::What::kUnit, data::Role::kTime, "min"},
        WrongCase{"SignFlipped", kHeader, [](Row r) { return Row{r.time_s, -r.current_a, r.voltage_v}; },
                  FindingKind::kCurrentSign, Fix::What::kDischargeNegative, data::Role::kCurrent, ""}),
    [](const auto& info) { return info.param.name; });

TEST(DataCheck, TheVoltageInMillivoltsSaysSoWithTheColumnToName) {
  const data::Recording r = flight_file("Test_Time(s),Current(A),Voltage(V)",
                                        [](Row x) { return Row{x.time_s, x.current_a, 1e3 * x.voltage_v}; });
  const auto f = check_recording(r, pack(), Use::kVoltage);
  ASSERT_EQ(f.size(), 1u);
  EXPECT_THAT(f[0].detail, HasSubstr("is the column in mV?"));
  EXPECT_EQ(f[0].fix->option, "--columns voltage=Voltage(V):mV");
  EXPECT_EQ(f[0].line, 2);
}

TEST(DataCheck, AColumnWithBlanksIsQuotedInTheFix) {
  const data::Recording r = flight_file("Test Time (s),Current (A),Voltage (V)",
                                        [](Row x) { return Row{x.time_s / 3600, x.current_a, x.voltage_v}; });
  const auto f = check_recording(r, pack(), Use::kVoltage);
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(f[0].fix->option, "--columns \"time=Test Time (s):h\"");
}

TEST(DataCheck, APackFileForCellDataIsTheWrongBatteryNotAUnit) {
  const auto f = check_recording(data::read_recording(source("tests/data/samples/arbin.csv")), pack(), Use::kVoltage);
  ASSERT_EQ(f.size(), 1u) << describe(f, "pack");
  EXPECT_EQ(f[0].kind, FindingKind::kVoltageRange);
  EXPECT_FALSE(f[0].fix.has_value());
  EXPECT_THAT(f[0].detail, HasSubstr("one cell's"));
}

TEST(DataCheck, MoreChargeThanThePackHoldsIsRefusedUnlessTheFileIsAProfile) {
  // 60 A for an hour on a 6.5 Ah pack: no voltage to judge by, but 9 times its charge.
  std::string text = "time_s,current_a\n";
  for (int k = 0; k <= 3600; ++k) text += fmt::format("{},60\n", k);
  const data::Recording r = data::parse_recording(text, "long.csv");
  const auto f = check_recording(r, pack(), Use::kVoltage);
  ASSERT_EQ(f.size(), 1u);
  EXPECT_EQ(f[0].kind, FindingKind::kChargeRange);
  EXPECT_TRUE(check_recording(r, pack(), Use::kProfile).empty());
}

TEST(DataCheck, ASignFlippedInAnArbinExportAsksForTheOtherConvention) {
  // Arbin counts discharge negative; a file written with it positive reads as a charge.
  const data::Recording good = data::read_recording(source("tests/data/samples/arbin.csv"));
  EXPECT_TRUE(check_recording(good, cell(), Use::kVoltage).empty());
  std::string text = "Data_Point,Test_Time(s),Current(A),Voltage(V)\n";
  int n = 1;
  for (Row x : flight()) {
    text += fmt::format("{},{:.9g},{:.9g},{:.9g}\n", n++, x.time_s, x.current_a, x.voltage_v);
  }
  const auto f = check_recording(data::parse_recording(text, "arbin-like.csv"), pack(), Use::kVoltage);
  ASSERT_EQ(f.size(), 1u) << describe(f, "pack");
  EXPECT_EQ(f[0].kind, FindingKind::kCurrentSign);
  EXPECT_EQ(f[0].fix->what, Fix::What::kDischargePositive);
  EXPECT_EQ(f[0].fix->option, "--discharge-positive");
}

TEST(DataCheck, AnSocEstimateOutsideThePacksRangeIsAFinding) {
  EXPECT_FALSE(check_soc_estimate(1.05, 1, 2).has_value());
  EXPECT_FALSE(check_soc_estimate(-0.05, 1, 2).has_value());
  const auto f = check_soc_estimate(1.27, 12.5, 17);
  ASSERT_TRUE(f.has_value());
  EXPECT_EQ(f->kind, FindingKind::kSocRange);
  EXPECT_EQ(f->line, 17);
  EXPECT_EQ(check_soc_estimate(-2.74, 1, 2)->kind, FindingKind::kSocRange);
}

TEST(DataCheck, RefusalIsAnInputErrorAtTheFirstLineConcerned) {
  const data::Recording r = flight_file(kHeader, [](Row x) { return Row{x.time_s, 1e3 * x.current_a, x.voltage_v}; });
  const auto f = check_recording(r, pack(), Use::kVoltage);
  ASSERT_EQ(f.size(), 1u);
  try {
    refuse_if_any(f, "flight.csv", "pack.toml");
    FAIL() << "not refused";
  } catch (const InputError& e) {
    EXPECT_EQ(e.file(), "flight.csv");
    EXPECT_EQ(e.line(), f[0].line);
    EXPECT_GT(e.line(), 2);
  }
  EXPECT_NO_THROW(refuse_if_any({}, "flight.csv", "pack.toml"));
}

}  // namespace
}  // namespace hilstand::datacheck
