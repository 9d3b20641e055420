#include "model/battery_file.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/error.h"
#include "support/input_error.h"

namespace hilstand {
namespace {

using ::testing::HasSubstr;

std::string profile_path(const std::string& name) { return std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/" + name; }

const char* kGoodParams = R"([battery]
name = "test"
source = "test"
[parameters]
q_max  = { value = 7856.3254, unit = "C" }
C_max  = { value = 7777, unit = "C" }
C_b0   = { value = 27.055726, unit = "F" }
C_b1   = { value = 2079.9, unit = "F" }
C_b2   = { value = 1.2, unit = "F" }
C_b3   = { value = -230, unit = "F" }
R_s    = { value = 0.0538926, unit = "ohm" }
C_s    = { value = 234.387, unit = "F" }
R_cp0  = { value = 0.0697776, unit = "ohm" }
R_cp1  = { value = 0.2204757, unit = "ohm" }
R_cp2  = -37.223
C_cp0  = { value = 14.8223, unit = "F" }
C_cp1  = { value = 0, unit = "F" }
C_cp2  = 0
R_self = { value = 1e4, unit = "ohm" }
)";

std::string error_of(const std::string& text) {
  return testing::input_error_of([&] { parse_battery_file("bad.toml", text); });
}

using testing::replace_first;

TEST(BatteryFile, ShippedFilesLoad) {
  EXPECT_EQ(load_battery_file(profile_path("nasa-18650-cell.toml")).params.q_max_c, 7856.3254);
  EXPECT_EQ(load_battery_file(profile_path("edge540-pack.toml")).params.C_max_c, 23400);
  EXPECT_NO_THROW(load_battery_file(profile_path("nasa-18650-5s2p.toml")));
}

TEST(BatteryFile, AcceptsOtherUnitSpellings) {
  const auto f = parse_battery_file("ok.toml", replace_first(kGoodParams, R"(C_max  = { value = 7777, unit = "C" })",
                                                       R"(C_max  = { value = 2160.277778, unit = "mAh" })"));
  EXPECT_NEAR(f.params.C_max_c, 7777, 1e-3);
}

TEST(BatteryFile, MissingKeyNamesFileLineAndKey) {
  const auto msg = error_of(replace_first(kGoodParams, "C_s    = { value = 234.387, unit = \"F\" }\n", ""));
  EXPECT_THAT(msg, HasSubstr("bad.toml:4:"));  // the [parameters] table that should hold it
  EXPECT_THAT(msg, HasSubstr("missing key 'C_s'"));
}

TEST(BatteryFile, UnknownKeyIsRejected) {
  const auto msg = error_of(std::string(kGoodParams) + "R_x = { value = 1, unit = \"ohm\" }\n");
  EXPECT_THAT(msg, HasSubstr("bad.toml:20:"));
  EXPECT_THAT(msg, HasSubstr("unknown key 'R_x'"));
}

TEST(BatteryFile, WrongUnitIsRejected) {
  const auto msg = error_of(replace_first(kGoodParams, R"(R_s    = { value = 0.0538926, unit = "ohm" })",
                                    R"(R_s    = { value = 0.0538926, unit = "F" })"));
  EXPECT_THAT(msg, HasSubstr("bad.toml:11:"));
  EXPECT_THAT(msg, HasSubstr("'R_s': unit \"F\" is not one of"));
}

TEST(BatteryFile, BareNumberWithoutUnitIsRejected) {
  const auto msg = error_of(replace_first(kGoodParams, R"(C_s    = { value = 234.387, unit = "F" })", "C_s = 234.387"));
  EXPECT_THAT(msg, HasSubstr("bad.toml:12:"));
  EXPECT_THAT(msg, HasSubstr("'C_s' expected { value = <number>, unit = \"F\" }"));
}

TEST(BatteryFile, WrongSignIsRejected) {
  const auto msg = error_of(replace_first(kGoodParams, R"(R_s    = { value = 0.0538926, unit = "ohm" })",
                                    R"(R_s    = { value = -0.05, unit = "ohm" })"));
  EXPECT_THAT(msg, HasSubstr("bad.toml:11:"));
  EXPECT_THAT(msg, HasSubstr("R_s: must be positive"));
}

TEST(BatteryFile, CbNotPositiveOverSocRangeIsRejected) {
  // C_b3 = -2200 makes C_b(1) = 27 + 2080 + 1.2 - 2200 < 0.
  const auto msg = error_of(replace_first(kGoodParams, R"(C_b3   = { value = -230, unit = "F" })",
                                    R"(C_b3   = { value = -2200, unit = "F" })"));
  EXPECT_THAT(msg, HasSubstr("C_b must be positive over SOC 0..1"));
}

TEST(BatteryFile, ReportsEveryProblemAtOnce) {
  std::string text = replace_first(kGoodParams, R"(R_s    = { value = 0.0538926, unit = "ohm" })",
                             R"(R_s    = { value = 0.05, unit = "V" })");
  text = replace_first(text, "C_cp2  = 0\n", "");
  text += "extra = 1\n";
  const auto msg = error_of(text);
  EXPECT_THAT(msg, HasSubstr("'R_s': unit"));
  EXPECT_THAT(msg, HasSubstr("missing key 'C_cp2'"));
  EXPECT_THAT(msg, HasSubstr("unknown key 'extra'"));
}

TEST(BatteryFile, SyntaxErrorNamesLine) {
  const auto msg = error_of("[battery]\nname = \"x\nsource = 1\n");
  EXPECT_THAT(msg, HasSubstr("bad.toml:2:"));
}

TEST(BatteryFile, MissingFileIsAClearError) {
  try {
    load_battery_file("/nonexistent/pack.toml");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("/nonexistent/pack.toml: cannot open"));
  }
}

// A topology cell that names the file itself, or a file that names it back,
// is an error with the chain of files (it used to recurse until SIGSEGV).
TEST(BatteryFile, TopologyThatIncludesItselfIsAChainNotACrash) {
  const std::string dir = std::string(HILSTAND_SOURCE_DIR) + "/tests/cli/data/bad/parts/";
  const std::string self = testing::input_error_of([&] { load_battery_file(dir + "self-cell.toml"); });
  EXPECT_THAT(self, HasSubstr("the battery files include each other: " + dir + "self-cell.toml includes " + dir +
                              "self-cell.toml"));
  const std::string pair = testing::input_error_of([&] { load_battery_file(dir + "cell-a.toml"); });
  EXPECT_THAT(pair, HasSubstr(dir + "cell-a.toml includes " + dir + "cell-b.toml includes " + dir + "cell-a.toml"));
}

// The scaling rule against hand-scaled numbers: 5S2P of the cell.
TEST(BatteryFile, TopologyScalesTheCellAsDocumented) {
  const BatteryParams cell = load_battery_file(profile_path("nasa-18650-cell.toml")).params;
  const BatteryParams pack = load_battery_file(profile_path("nasa-18650-5s2p.toml")).params;
  EXPECT_DOUBLE_EQ(pack.q_max_c, 2 * 7856.3254);
  EXPECT_DOUBLE_EQ(pack.C_max_c, 2 * 7777.0);
  EXPECT_DOUBLE_EQ(pack.C_b1_f, 2079.9 * 2 / 5);
  EXPECT_DOUBLE_EQ(pack.C_s_f, 234.387 * 2 / 5);
  EXPECT_DOUBLE_EQ(pack.R_s_ohm, 0.0538926 * 5 / 2);
  EXPECT_DOUBLE_EQ(pack.R_self_ohm, 1e4 * 5 / 2);
  // Voltages are five cells' and time constants are the cell's.
  const BatteryModel c(cell), p(pack);
  for (double soc : {0.0, 0.3, 0.7, 1.0}) EXPECT_NEAR(p.open_circuit_voltage_v(soc), 5 * c.open_circuit_voltage_v(soc), 1e-9);
  EXPECT_NEAR(pack.R_s_ohm * pack.C_s_f, cell.R_s_ohm * cell.C_s_f, 1e-12);
}

// The reference's hand-scaled Edge pack is the cell scaled by its charge ratio
// 23400/7777 and by 5 in voltage: our rule reproduces its C_b coefficients.
TEST(BatteryFile, HandScaledEdgePackMatchesTheScalingRule) {
  const BatteryParams cell = load_battery_file(profile_path("nasa-18650-cell.toml")).params;
  const BatteryParams edge = load_battery_file(profile_path("edge540-pack.toml")).params;
  const BatteryParams scaled = scale_cell_to_pack(cell, 5, 23400.0 / 7777.0);
  EXPECT_NEAR(scaled.q_max_c, edge.q_max_c, 0.01);
  EXPECT_NEAR(scaled.C_b0_f, edge.C_b0_f, 1e-4);
  EXPECT_NEAR(scaled.C_b1_f, edge.C_b1_f, 1e-2);
  EXPECT_NEAR(scaled.C_b2_f, edge.C_b2_f, 1e-5);
  EXPECT_NEAR(scaled.C_b3_f, edge.C_b3_f, 1e-3);
}

TEST(BatteryFile, OverridesReplaceOnlyQmaxAndRs) {
  const BatteryParams base = load_battery_file(profile_path("edge540-pack.toml")).params;
  const BatteryParams p = apply_overrides(base, {.q_max_c = 23000.0, .R_s_ohm = 0.025});
  EXPECT_EQ(p.q_max_c, 23000.0);
  EXPECT_EQ(p.R_s_ohm, 0.025);
  EXPECT_EQ(p.C_s_f, base.C_s_f);
  EXPECT_EQ(apply_overrides(base, {}).q_max_c, base.q_max_c);
}

}  // namespace
}  // namespace hilstand

namespace hilstand {
namespace {

// What a run stores of a pack file that includes a cell file: both files' bytes,
// and from those alone (the disk not read) the same parameters.
TEST(BatteryFileInputs, APackAndTheCellItIncludesAreReadBackFromTheirBytesAlone) {
  const std::string path = profile_path("nasa-18650-5s2p.toml");
  const BatteryFile from_disk = load_battery_file(path);
  ASSERT_EQ(from_disk.files_read.size(), 2u);
  EXPECT_EQ(from_disk.files_read[0].first, path);
  std::vector<std::string> asked;
  const BatteryFile from_bytes =
      parse_battery_file(path, from_disk.files_read[0].second, [&](const std::string& cell) {
        asked.push_back(cell);
        for (const auto& [p, bytes] : from_disk.files_read) {
          if (p == cell) return bytes;
        }
        throw InputError(cell, 0, "not stored");
      });
  EXPECT_EQ(asked, std::vector<std::string>{from_disk.files_read[1].first});
  EXPECT_DOUBLE_EQ(from_bytes.params.q_max_c, from_disk.params.q_max_c);
  EXPECT_DOUBLE_EQ(from_bytes.params.R_s_ohm, from_disk.params.R_s_ohm);
  EXPECT_DOUBLE_EQ(from_bytes.params.C_b1_f, from_disk.params.C_b1_f);
}

}  // namespace
}  // namespace hilstand
