// The electronic load as the parasitic load, on the real hilstand and
// hilstand-sim processes (virtual time): resistances no relay combination
// makes, a resistance profile, the input off at the end, and the runner's
// current-balance cross-check catching a load that ignores its commands.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <cmath>
#include <algorithm>
#include <cstdlib>
#include <filesystem>

#include "e2e_fixture.h"

namespace hilstand::e2e {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

class EloadRun : public ::testing::Test {
 protected:
  EloadRun() { ::setenv("HILSTAND_STATE_DIR", dir_.file("state").c_str(), 1); }
  ~EloadRun() override { ::unsetenv("HILSTAND_STATE_DIR"); }

  // The shipped eload rig with absolute battery paths, plus `faults`.
  std::string rig(const std::string& faults = "") {
    std::string text = shipped_rig_text("edge540-eload-stand.toml");
    text.append("\n").append(faults);
    return dir_.write("rig.toml", text);
  }
  std::string experiment(const std::string& rig_path, const std::string& parasitic) {
    ExperimentSpec spec;
    spec.stand = "rig = \"" + rig_path + "\"\nchannel = 1\nload = \"eload\"\n";
    spec.profile_path = constant_profile(dir_, 40.0, 20.0);
    spec.watchdog_s = 2.0;
    spec.extra = parasitic;
    return dir_.write("experiment.toml", experiment_toml(spec));
  }
  int run(const std::string& file) {
    auto child = start_hilstand_run(dir_, file, db_);
    const int status = child->wait(60s);
    output_ = child->output();
    return status;
  }
  // The largest |(battery - cycler current) - V / R| over the samples in [from, to) s.
  double worst_residual_error_a(double from_s, double to_s, double ohm) {
    return scalar_double(db_, fmt::format("SELECT MAX(ABS((battery_current_a - cycler_current_a) - string_voltage_v / "
                                          "{})) FROM samples WHERE run_id = 1 AND time_s >= {} AND time_s < {}",
                                          ohm, from_s, to_s));
  }
  double worst_residual_a(double from_s, double to_s) {
    return scalar_double(db_, fmt::format("SELECT MAX(ABS(battery_current_a - cycler_current_a)) FROM samples WHERE "
                                          "run_id = 1 AND time_s >= {} AND time_s < {}",
                                          from_s, to_s));
  }

  TempDir dir_;
  std::string db_ = dir_.file("results.db");
  std::string output_;
};

TEST_F(EloadRun, InjectsResistancesNoRelayCombinationMakesAndAProfileThenEndsWithTheInputOff) {
  const std::string profile = dir_.write("steps.csv", "# a stepped resistance\ntime_s,resistance_ohm\n0,12\n5,4.2\n10,open\n");
  const std::string file = experiment(
      rig(), "[[parasitic]]\nat = { value = 5, unit = \"s\" }\nuntil = { value = 15, unit = \"s\" }\n"
             "resistance = { value = 7.5, unit = \"ohm\" }\n"
             "[[parasitic]]\nat = { value = 20, unit = \"s\" }\nprofile = \"" + profile + "\"\n"
             "[[parasitic]]\nat = { value = 35, unit = \"s\" }\nresistance = { value = 3.3, unit = \"ohm\" }\n");
  ASSERT_EQ(run(file), 0) << output_;
  const auto rs = runs(db_);
  ASSERT_EQ(rs.size(), 1u);
  EXPECT_EQ(rs[0].outcome, RunOutcome::kCompleted) << rs[0].reason;
  // While connected, the residual current is V / R (the rig's noise is about 11 mA; one tick to switch).
  EXPECT_LT(worst_residual_error_a(5.2, 15.0, 7.5), 0.1);
  EXPECT_LT(worst_residual_error_a(20.2, 25.0, 12), 0.1);
  EXPECT_LT(worst_residual_error_a(25.2, 30.0, 4.2), 0.1);
  EXPECT_LT(worst_residual_error_a(35.2, 40.0, 3.3), 0.1);
  EXPECT_GT(worst_residual_a(5.2, 15.0), 4.0);  // about 37 V / 7.5 ohm: really there
  // Nothing across the string in between.
  EXPECT_LT(worst_residual_a(15.2, 20.0), 0.1);
  EXPECT_LT(worst_residual_a(30.2, 35.0), 0.1);
  // Connected to the end: the stop switched the input off and measured it off
  // (a residual at the stop would be an unsafe_stop).
  const auto kinds = event_kinds(db_, 1);
  EXPECT_EQ(std::count(kinds.begin(), kinds.end(), "relay_switch"), 6);
  EXPECT_THAT(output_, Not(HasSubstr("UNSAFE")));
}

TEST_F(EloadRun, ALoadThatIgnoresItsCommandsFailsTheRunOnTheCurrentBalance) {
  const std::string file =
      experiment(rig("[[fault]]\nkind = \"ignore_eload\"\ntarget = \"eload\"\nat = { value = 0, unit = \"s\" }\n"),
                 "[[parasitic]]\nat = { value = 5, unit = \"s\" }\nresistance = { value = 7.5, unit = \"ohm\" }\n");
  EXPECT_EQ(run(file), 4) << output_;
  const auto rs = runs(db_);
  ASSERT_EQ(rs.size(), 1u);
  EXPECT_EQ(rs[0].outcome, RunOutcome::kFailed);
  EXPECT_THAT(rs[0].reason, HasSubstr("current balance"));
}

TEST_F(EloadRun, AResistanceOutsideTheLoadsRangeOrABadProfileRowIsCaughtBeforeAnythingIsEnergised) {
  const std::string profile = dir_.write("bad.csv", "time_s,resistance_ohm\n0,10\n5,-3\n");
  const std::string file = experiment(
      rig(), "[[parasitic]]\nat = { value = 5, unit = \"s\" }\nuntil = { value = 10, unit = \"s\" }\n"
             "resistance = { value = 2000, unit = \"ohm\" }\n"
             "[[parasitic]]\nat = { value = 20, unit = \"s\" }\nprofile = \"" + profile + "\"\n");
  EXPECT_EQ(run(file), 2) << output_;
  EXPECT_THAT(output_, HasSubstr(profile + ":3"));
  EXPECT_THAT(output_, HasSubstr("'-3' is not a positive resistance"));
  EXPECT_FALSE(std::filesystem::exists(db_) && !runs(db_).empty());
}

// `hilstand probe` checks the electronic load too: it answers, its input is
// off, it sees the string; with --click-relays it draws V / R and stops.
TEST_F(EloadRun, ProbeChecksTheLoadAndUnderClickRelaysSeesItDrawAndStop) {
  const std::string file =
      experiment(rig(), "[[parasitic]]\nat = { value = 5, unit = \"s\" }\nresistance = { value = 7.5, unit = \"ohm\" }\n");
  Child probe({binary("hilstand"), "probe", file, "--click-relays"}, dir_.file("probe.log"));
  EXPECT_EQ(probe.wait(60s), 0) << probe.output();
  const std::string out = probe.output();
  EXPECT_THAT(out, HasSubstr("OK   electronic load"));
  EXPECT_THAT(out, HasSubstr("input off (read back), constant-resistance mode"));
  EXPECT_THAT(out, HasSubstr("switches: input on at 7.5 ohm"));
  EXPECT_THAT(out, HasSubstr("input off at the end (read back)"));
}

TEST_F(EloadRun, ProbeFailsALoadThatSaysItsInputIsOnButConductsNothing) {
  const std::string file =
      experiment(rig("[[fault]]\nkind = \"ignore_eload\"\ntarget = \"eload\"\nat = { value = 0, unit = \"s\" }\n"),
                 "[[parasitic]]\nat = { value = 5, unit = \"s\" }\nresistance = { value = 7.5, unit = \"ohm\" }\n");
  Child probe({binary("hilstand"), "probe", file, "--click-relays"}, dir_.file("probe.log"));
  EXPECT_EQ(probe.wait(60s), 1) << probe.output();
  EXPECT_THAT(probe.output(), HasSubstr("FAIL electronic load: did not draw"));
  EXPECT_THAT(probe.output(), HasSubstr("conducts nothing"));
}

}  // namespace
}  // namespace hilstand::e2e
