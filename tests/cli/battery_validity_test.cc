// A battery parameter set that is not a physical battery is refused by every
// command that models a battery with it, before it is used (exit 2, the file,
// the parameter and the SOC named). The set is the one formerly shipped as
// profiles/batteries/lab-stand-B1.toml (tests/model/data/former-lab-stand-B1.toml).

#include <unistd.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "support/shell_command.h"

namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

hilstand::testing::CommandResult run(const std::string& args) {
  return hilstand::testing::run_shell(std::string(HILSTAND_BINARY_DIR) + "/bin/hilstand " + args);
}

std::string source(const std::string& rel) { return std::string(HILSTAND_SOURCE_DIR) + "/" + rel; }

const std::string kFormerB1 = source("tests/model/data/former-lab-stand-B1.toml");
// What every command says of it, after the file name.
const std::string kRefusal =
    "not a physical battery (q_max): C_b at SOC 0.00 is 16.3 F but q_max - C_max = 475 C: the open-circuit "
    "voltage rises below SOC 0.31";

class BatteryValidityCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("hilstand-validity-" + std::to_string(::getpid()) + "-" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string write(const std::string& name, const std::string& text) {
    const auto path = (dir_ / name).string();
    std::ofstream(path) << text;
    return path;
  }
  // A constant 3.25 A (C/2) discharge, 10 s at 1 Hz, with a plausible voltage.
  std::string constant_discharge() {
    std::string csv = "time_s,current_a,voltage_v\n";
    for (int k = 0; k <= 10; ++k) csv += std::to_string(k) + ",3.25,20.8\n";
    return write("c.csv", csv);
  }
  fs::path dir_;
};

TEST_F(BatteryValidityCli, SimulateRefusesTheFormerLabStandB1) {
  const auto out = (dir_ / "sim.csv").string();
  const auto r = run("simulate --battery " + kFormerB1 + " --profile " + constant_discharge() + " --out " + out);
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr(kFormerB1 + ": " + kRefusal));
  EXPECT_THAT(r.output, HasSubstr("under a constant 3.25 A discharge from full the terminal voltage falls to 19.20 V"));
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(BatteryValidityCli, EstimateAndFitRefuseItBeforeUsingIt) {
  const auto data = constant_discharge();
  const auto e = run("estimate --battery " + kFormerB1 + " --data " + data);
  EXPECT_EQ(e.status, 2) << e.output;
  EXPECT_THAT(e.output, HasSubstr(kRefusal));
  const auto out = (dir_ / "fitted.toml").string();
  const auto f = run("fit --data " + data + " --battery " + kFormerB1 + " -o " + out + " --quiet");
  EXPECT_EQ(f.status, 2) << f.output;
  EXPECT_THAT(f.output, HasSubstr(kFormerB1 + ": the start parameters: " + kRefusal));
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(BatteryValidityCli, PrognoseRefusesIt) {
  std::string csv = "time_s,battery_current_a,motor_current_a,pack1_voltage_v,pack2_voltage_v\n";
  for (int k = 0; k <= 10; ++k) csv += std::to_string(k) + ",3.25,3.25,20.8,20.8\n";
  const auto r = run("prognose --battery " + kFormerB1 + " --plan " + source("profiles/flightplans/edge540-sample.toml") +
                     " --string b12 --data " + write("run.csv", csv));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr(kRefusal));
}

// validate (and so run) refuses an experiment with it as a pack, and one whose
// per-pack q_max override takes the valid nominal file out of the region.
TEST_F(BatteryValidityCli, ValidateRefusesThePackFileAndAnOverrideThatLeavesTheRegion) {
  const auto r = run("validate " + source("tests/cli/data/bad/battery-voltage-rises-in-discharge.toml"));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("battery-voltage-rises-in-discharge.toml:10:1: pack 1 ("));
  EXPECT_THAT(r.output, HasSubstr("former-lab-stand-B1.toml', up to 100 A): " + kRefusal));
  const auto o = run("validate " + source("tests/cli/data/bad/battery-override-leaves-the-valid-region.toml"));
  EXPECT_EQ(o.status, 2) << o.output;
  EXPECT_THAT(o.output, HasSubstr("pack 2 ("));
  EXPECT_THAT(o.output, HasSubstr("with this pack's overrides, up to 100 A): not a physical battery (q_max)"));
}

// Every shipped experiment and campaign names only valid batteries.
TEST_F(BatteryValidityCli, EveryShippedExperimentValidates) {
  int files = 0;
  for (const auto& entry : fs::directory_iterator(source("experiments"))) {
    if (entry.path().extension() != ".toml") continue;
    const auto r = run("validate " + entry.path().string());
    EXPECT_EQ(r.status, 0) << entry.path() << "\n" << r.output;
    ++files;
  }
  EXPECT_GE(files, 10);
}

}  // namespace
