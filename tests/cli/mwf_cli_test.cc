// `hilstand inspect` and `hilstand simulate --profile` on Maccor waveforms
// (.mwf): the public US06 file, and small files of our own for what no real
// file here shows (power rows, refused fields).

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "support/shell_command.h"

namespace {

using ::testing::HasSubstr;
using ::testing::Not;
namespace fs = std::filesystem;

hilstand::testing::CommandResult run(const std::string& args) {
  return hilstand::testing::run_shell(std::string(HILSTAND_BINARY_DIR) + "/bin/hilstand " + args);
}
std::string source(const std::string& rel) { return std::string(HILSTAND_SOURCE_DIR) + "/" + rel; }
const std::string kUs06 = source("../shared/data/real/waveforms/beep-US06_reference_custom_settings.mwf");

class MwfCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("hilstand-mwf-cli-" + std::to_string(::getpid()) + "-" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string write(const std::string& name, const std::string& text) {
    const auto path = (dir_ / name).string();
    std::ofstream(path, std::ios::binary) << text;
    return path;
  }
  fs::path dir_;
};

TEST_F(MwfCli, InspectShowsTheUs06WaveformsRowsDurationRangeLimitsAndEnds) {
  if (!fs::exists(kUs06)) GTEST_SKIP() << "the public data is not here: " << kUs06;
  const auto r = run("inspect " + kUs06);
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("Maccor waveform (.MWF), 560 rows read\n"));
  EXPECT_THAT(r.output, HasSubstr("duration        600 s"));
  EXPECT_THAT(r.output, HasSubstr("424 discharge, 136 charge, 0 rest; 560 current (I), 0 power (P)"));
  EXPECT_THAT(r.output, HasSubstr("    -0.65307 .. 1            A"));
  EXPECT_THAT(r.output, HasSubstr("424 discharge rows: power at most 3 W (P)"));
  EXPECT_THAT(r.output, HasSubstr("136 charge rows: the waveform step ends at V >= 4.199999 V"));
  EXPECT_THAT(r.output, Not(HasSubstr("refused")));
}

TEST_F(MwfCli, InspectNamesEveryRefusedLineAndFieldAndExitsTwo) {
  const auto f = write("odd.MWF",
                       "D\tP\t12\t_\t_\t2\tV\t<=\t3\t_\t_\t_\r\n"
                       "D\tV\t3.9\t_\t_\t1\tV\t<=\t3\tT\t1\tA\r\n"
                       "C\tI\t1\t_\t_\t1\tI\t<=\t0.05\tT\t1\tA\r\n");
  const auto r = run("inspect " + f);
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("1 row read, 2 problems refused"));
  EXPECT_THAT(r.output, HasSubstr("refused: line 2, field 2 (control mode)"));
  EXPECT_THAT(r.output, HasSubstr("refused: line 3, field 7 (end mode)"));
  EXPECT_THAT(r.output, HasSubstr("power                     12 .. 12           W"));
}

TEST_F(MwfCli, SimulateRunsAWaveformWithPowerRowsConvertedAlongTheBattery) {
  const auto f = write("drive.mwf",
                       "D\tI\t1\t_\t_\t10\tV\t<=\t3\tT\t1\tA\r\n"
                       "D\tP\t4\t_\t_\t10\tV\t<=\t3\tT\t1\tA\r\n");
  const auto out = (dir_ / "sim.csv").string();
  const auto r = run("simulate --battery " + source("profiles/batteries/nasa-18650-cell.toml") + " --profile " + f +
                     " --out " + out);
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("1 power row and 0 rows with a current, power or resistance limit are converted"));
  EXPECT_THAT(r.output, HasSubstr("profile done at 20.00 s"));
  std::ifstream in(out);
  std::string header, line, last_power;
  std::getline(in, header);
  EXPECT_EQ(header, "time_s,current_a,voltage_v,soc");
  int rows = 0;
  double p_min = 1e9, p_max = 0;
  while (std::getline(in, line)) {
    ++rows;
    double t = 0, i = 0, v = 0, soc = 0;
    ASSERT_EQ(std::sscanf(line.c_str(), "%lf,%lf,%lf,%lf", &t, &i, &v, &soc), 4) << line;
    if (t > 10.05 && t < 19.95) p_min = std::min(p_min, i * v), p_max = std::max(p_max, i * v);
  }
  EXPECT_GT(rows, 190);
  // At constant power the current follows the voltage: 4 W within the model's one-step lag.
  EXPECT_NEAR(p_min, 4.0, 0.01);
  EXPECT_NEAR(p_max, 4.0, 0.01);
}

// An experiment whose [profile] current is a waveform loads: the checks that
// read a CSV profile's table (its clock, the channel's range) leave the rows alone.
TEST_F(MwfCli, AnExperimentWithAWaveformProfileValidates) {
  const std::string cell = source("profiles/batteries/nasa-18650-cell.toml");
  const auto rig = write("rig.toml",
                         "[rig]\nname = \"one cell\"\nseed = 6\nsystem_id = \"HILSTAND-SIM-CELL\"\n"
                         "physics_step = { value = 0.1, unit = \"s\" }\nwatchdog = { value = 2, unit = \"s\" }\n"
                         "[[channel]]\ninitial_soc = 0.8\n  [[channel.pack]]\n  battery = \"" + cell + "\"\n"
                         "  min_voltage = { value = 2.9, unit = \"V\" }\n");
  const auto wave = write("drive.mwf",
                          "R\tI\t0\t_\t_\t2\tV\t<=\t3\tT\t0.1\tA\r\n"
                          "D\tI\t0.5\t_\t_\t10\tV\t<=\t3\tT\t0.1\tA\r\n"
                          "C\tI\t0.2\t_\t_\t5\tV\t>=\t4.2\tT\t0.1\tA\r\n");
  std::string demand = "time_s,current_a\n";
  for (int k = 0; k <= 170; ++k) demand += std::to_string(k * 0.1) + ",0.5\n";
  const auto recorded = write("demand.csv", demand);
  const auto e = write(
      "e.toml",
      "[experiment]\nname = \"wave\"\nseed = 1\n[stand]\nrig = \"" + rig + "\"\nchannel = 1\n"
      "[battery]\ninitial_soc = 0.8\n[[battery.pack]]\nfile = \"" + cell + "\"\n"
      "[profile]\ncurrent = \"" + wave + "\"\n[flight_plan]\nrecorded = \"" + recorded + "\"\n"
      "[safety]\npack_min_voltage = { value = 3.0, unit = \"V\" }\npack_max_voltage = { value = 4.25, unit = \"V\" }\n"
      "max_discharge_current = { value = 2, unit = \"A\" }\nmax_charge_current = { value = 1, unit = \"A\" }\n"
      "watchdog = { value = 2, unit = \"s\" }\n"
      "[prognoser]\nprediction_interval = { value = 60, unit = \"s\" }\nload_bound_fraction = 0.3\n"
      "detection_threshold = { value = 0.5, unit = \"A\" }\n");
  const auto r = run("validate " + e);
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, Not(HasSubstr("bad row")));
}

}  // namespace
