// What an experiment asks of its packs and of the cycler, checked against the
// packs' own model when the file is read: each problem at its key (or its CSV
// row), with what was found and what would fix it.

#include <unistd.h>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "experiments/experiment.h"

#include "support/temp_dir.h"

namespace hilstand::experiments {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

// Two Edge-540T packs (20.91 V at full charge, 6.5 Ah) on a rig, 10 s of 20 A.
constexpr const char* kExperiment = R"([experiment]
name = "t"
seed = 5
[stand]
rig = "stand.toml"
channel = 1
[battery]
initial_soc = 1.0
[[battery.pack]]
file = "pack.toml"
[[battery.pack]]
file = "pack.toml"
[profile]
current = "flight.csv"
[flight_plan]
recorded = "flight.csv"
[safety]
pack_min_voltage = { value = 17, unit = "V" }
pack_max_voltage = { value = 21.25, unit = "V" }
max_discharge_current = { value = 50, unit = "A" }
max_charge_current = { value = 0, unit = "A" }
watchdog = { value = 2, unit = "s" }
[prognoser]
prediction_interval = { value = 10, unit = "s" }
load_bound_fraction = 0.3
detection_threshold = { value = 500, unit = "mA" }
)";

class PhysicalCheck : public ::testing::Test {
 protected:
  PhysicalCheck() {
    std::ifstream pack(std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/edge540-pack.toml");
    std::ostringstream text;
    text << pack.rdbuf();
    write("pack.toml", text.str());
    std::string csv = "time_s,current_a\n";
    for (int i = 0; i <= 100; ++i) csv += fmt::format("{:.1f},20\n", i * 0.1);
    write("flight.csv", csv);
    write("stand.toml", "[rig]\nname = \"r\"\n[[channel]]\n[[channel.pack]]\n[[channel.pack]]\n");
  }
  std::string write(const std::string& rel, const std::string& text) {
    std::ofstream(dir_ / rel) << text;
    return (dir_ / rel).string();
  }
  // The experiment with each `from` replaced by its `to`.
  std::vector<Diagnostic> problems(std::vector<std::pair<std::string, std::string>> edits) {
    text_ = kExperiment;
    for (const auto& [from, to] : edits) {
      const auto at = text_.find(from);
      EXPECT_NE(at, std::string::npos) << from;
      if (at != std::string::npos) text_.replace(at, from.size(), to);
    }
    return read_experiment(write("e.toml", text_)).diagnostics;
  }
  std::int64_t line_of(const std::string& needle) const {
    const auto at = text_.find(needle);
    return at == std::string::npos ? -1 : 1 + std::count(text_.begin(), text_.begin() + static_cast<long>(at), '\n');
  }
  static std::string all(const std::vector<Diagnostic>& ds) {
    std::string s;
    for (const auto& d : ds) s += d.format() + "\n";
    return s;
  }

  hilstand::testing::TempDir tmp_{"hilstand-physical-check"};
  fs::path dir_ = tmp_.path();
  std::string text_;
};

TEST_F(PhysicalCheck, TheShippedPackWithThePapersLimitsIsValid) {
  const auto ds = problems({});
  EXPECT_TRUE(ds.empty()) << all(ds);
}

TEST_F(PhysicalCheck, APackMaxVoltageThePackAlreadyExceedsAtItsInitialSocIsRefusedAtTheKey) {
  const auto ds = problems({{"value = 21.25", "value = 20"}});
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_EQ(ds[0].file, (dir_ / "e.toml").string());
  EXPECT_EQ(ds[0].line, line_of("pack_max_voltage"));
  EXPECT_EQ(ds[0].column, 20);  // the value, after "pack_max_voltage = "
  EXPECT_THAT(ds[0].message, HasSubstr("'pack_max_voltage' = 20 V is at or below the open-circuit voltage of pack 1"));
  EXPECT_THAT(ds[0].message, HasSubstr("(20.91 V; 20.91 V at full charge)"));
}

TEST_F(PhysicalCheck, APackMaxVoltageBelowFullChargeIsRefusedWhenTheRunMayCharge) {
  const std::vector<std::pair<std::string, std::string>> low = {{"initial_soc = 1.0", "initial_soc = 0.5"},
                                                                {"value = 21.25", "value = 20"}};
  EXPECT_TRUE(problems(low).empty()) << "discharge only from 19.10 V: the limit is never reached";
  auto charging = low;
  charging.push_back({"max_charge_current = { value = 0", "max_charge_current = { value = 2"});
  const auto ds = problems(charging);
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_EQ(ds[0].line, line_of("pack_max_voltage"));
  EXPECT_THAT(ds[0].message, HasSubstr("is below the full-charge voltage of pack 1"));
  EXPECT_THAT(ds[0].message, HasSubstr("20.91 V"));
}

TEST_F(PhysicalCheck, ACutOffAtOrAboveTheStartingVoltageIsRefusedAtTheKey) {
  const auto ds = problems({{"pack_min_voltage = { value = 17", "pack_min_voltage = { value = 19.5"},
                            {"initial_soc = 1.0", "initial_soc = 0.5"}});
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_EQ(ds[0].line, line_of("pack_min_voltage"));
  EXPECT_THAT(ds[0].message, HasSubstr("'pack_min_voltage' = 19.5 V is at or above the open-circuit voltage of pack 1 "
                                       "('"));
  EXPECT_THAT(ds[0].message, HasSubstr("pack.toml') at the initial SOC 0.5 (19.10 V)"));
}

TEST_F(PhysicalCheck, LimitsNoPackCanReachAreNotPhysical) {
  const auto ds = problems({{"max_discharge_current = { value = 50", "max_discharge_current = { value = 1e308"},
                            {"max_charge_current = { value = 0", "max_charge_current = { value = 1000"},
                            {"value = 21.25", "value = 1e300"}});
  ASSERT_EQ(ds.size(), 3u) << all(ds);
  std::vector<std::int64_t> lines;
  for (const auto& d : ds) {
    EXPECT_THAT(d.message, HasSubstr("is not a physical limit for these packs"));
    lines.push_back(d.line);
  }
  std::sort(lines.begin(), lines.end());
  EXPECT_EQ(lines, (std::vector<std::int64_t>{line_of("pack_max_voltage"), line_of("max_discharge_current"),
                                               line_of("max_charge_current")}));
  EXPECT_THAT(all(ds), HasSubstr("no pack is rated above 100 C (650 A)"));
}

TEST_F(PhysicalCheck, AProfileThatStartsBeforeZeroIsRefusedAtItsFirstRow) {
  write("early.csv", "time_s,current_a\n# starts early\n-1.0,20\n-0.9,20\n-0.8,20\n");
  const auto ds = problems({{"flight.csv", "early.csv"}});
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_EQ(ds[0].file, (dir_ / "early.csv").string());
  EXPECT_EQ(ds[0].line, 3);
  EXPECT_EQ(ds[0].column, 1);
  EXPECT_THAT(ds[0].message, HasSubstr("starts before 0 s"));
}

TEST_F(PhysicalCheck, AProfileStepBelowTheCyclersTickIsRefusedAtItsRow) {
  write("fine.csv", "time_s,current_a\n0,20\n1e-300,20\n2e-300,20\n");
  const auto ds = problems({{"flight.csv", "fine.csv"}});
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_EQ(ds[0].file, (dir_ / "fine.csv").string());
  EXPECT_EQ(ds[0].line, 3);
  EXPECT_THAT(ds[0].message, HasSubstr("the cycler steps every 0.01 s"));
  // A 10 ms step is the tick itself: accepted.
  std::string csv = "time_s,current_a\n";
  for (int i = 0; i <= 100; ++i) csv += fmt::format("{:.2f},20\n", i * 0.01);
  write("tick.csv", csv);
  EXPECT_TRUE(problems({{"flight.csv", "tick.csv"}}).empty());
}

TEST_F(PhysicalCheck, AFileWithProblemsStillGivesWhatWasReadForTheStandCheck) {
  const auto loaded = read_experiment(write("e.toml", std::string(kExperiment).replace(
                                                          std::string(kExperiment).find("seed = 5"), 8, "seed = -1")));
  ASSERT_FALSE(loaded.ok());
  EXPECT_FALSE(loaded.value.has_value());
  ASSERT_TRUE(loaded.partial.has_value());
  EXPECT_EQ(loaded.partial->stand.rig_path, (dir_ / "stand.toml").string());
  EXPECT_EQ(loaded.partial->battery.packs.size(), 2u);
}

}  // namespace
}  // namespace hilstand::experiments
