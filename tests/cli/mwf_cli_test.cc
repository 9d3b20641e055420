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

}  // namespace
