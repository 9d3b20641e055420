// The stand is cross-checked, not believed: each way a cycler, a
// relay board or a second client can lie, on the real hilstand and
// hilstand-sim processes. Misbehaviours the simulator scripts (a relay stuck,
// set points ignored, a wrong aux voltage, a throttle storm) run in virtual
// time on a rig hilstand starts itself; a second client and slow replies need
// a simulator the test started in real time, as the reliability tests do.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <algorithm>
#include <cstdlib>
#include <functional>
#include <vector>

#include "e2e_fixture.h"

namespace hilstand::e2e {
namespace {

using ::testing::AnyOf;
using ::testing::HasSubstr;
using ::testing::IsEmpty;
using ::testing::Not;

constexpr int kExitOk = 0, kExitAborted = 3, kExitFailed = 4, kExitUnsafe = 5;

// The shipped Edge-540 stand with absolute battery paths and a 2 s watchdog.
std::string shipped_rig(const TempDir& dir, const std::string& name = "rig.toml", const std::string& extra = "") {
  std::string text = shipped_rig_text("edge540-stand.toml");
  text = std::regex_replace(text, std::regex("watchdog = \\{ value = [0-9.]+"), std::string("watchdog = { value = 2"));
  text.append("\n").append(extra);
  return dir.write(name, text);
}

// Every test gets its own state directory, where unsafe stops are remembered.
class StateDir : public ::testing::Test {
 protected:
  StateDir() { ::setenv("HILSTAND_STATE_DIR", dir_.file("state").c_str(), 1); }
  ~StateDir() override { ::unsetenv("HILSTAND_STATE_DIR"); }

  TempDir dir_;
  std::string db_ = dir_.file("results.db");
};

// A rig hilstand starts in virtual time: the shipped stand plus `faults`.
class ScriptedRig : public StateDir {
 protected:
  std::string rig(const std::string& faults) { return shipped_rig(dir_, "rig.toml", faults); }
  std::string experiment(const std::string& rig_path, std::vector<std::pair<double, double>> parasitic = {}) {
    ExperimentSpec spec;
    spec.stand = "rig = \"" + rig_path + "\"\nchannel = 1\n";
    spec.profile_path = constant_profile(dir_, 10.0, 20.0);
    spec.parasitic = std::move(parasitic);
    spec.watchdog_s = 2.0;
    return dir_.write("experiment.toml", experiment_toml(spec));
  }
  // Runs it to the end; returns the exit status.
  int run(const std::string& file, std::vector<std::string> extra = {}, const std::string& log = "hilstand.log") {
    auto child = start_hilstand_run(dir_, file, db_, std::move(extra), {}, log);
    const int status = child->wait(60s);
    output_ = child->output();
    return status;
  }
  bool no_cutoff_event(std::int64_t run_id) {
    const auto kinds = event_kinds(db_, run_id);
    return std::find(kinds.begin(), kinds.end(), "cutoff") == kinds.end();
  }
  std::string output_;
};

// A relay stuck closed: the stop opens every relay, the current balance says
// a resistor is still across the string. Not completed, exit 5, and the next
// run on that stand refuses until acknowledged.
TEST_F(ScriptedRig, RelayStuckClosedIsAnUnsafeStopAndTheNextRunWaitsForAnAcknowledgement) {
  const std::string rig_path = rig(
      "[[fault]]\nkind = \"stick_relay\"\ntarget = \"relay\"\nat = { value = 3, unit = \"s\" }\nrelay = 1\n"
      "state = \"closed\"\n");
  const std::string file = experiment(rig_path, {{2.0, 10.0}});

  ASSERT_EQ(run(file), kExitUnsafe) << output_;
  auto all = runs(db_);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kUnsafeStop);
  EXPECT_THAT(all[0].reason, HasSubstr("UNSAFE STOP"));
  EXPECT_THAT(all[0].reason, HasSubstr("stuck closed"));
  EXPECT_THAT(output_, HasSubstr("--acknowledge-unsafe"));

  // The same stand again: refused before anything is opened or written.
  EXPECT_EQ(run(file, {}, "second.log"), kExitUnsafe) << output_;
  EXPECT_THAT(output_, HasSubstr("refusing to start"));
  EXPECT_THAT(output_, HasSubstr("--acknowledge-unsafe"));
  EXPECT_EQ(runs(db_).size(), 1u);

  // Repaired (the fault gone) and acknowledged: it runs, and the stand is trusted again.
  shipped_rig(dir_);
  EXPECT_EQ(run(file, {"--acknowledge-unsafe"}, "third.log"), kExitOk) << output_;
  EXPECT_EQ(run(file, {}, "fourth.log"), kExitOk) << output_;
  all = runs(db_);
  ASSERT_EQ(all.size(), 3u);
  EXPECT_EQ(all[1].outcome, RunOutcome::kCompleted) << all[1].reason;
  EXPECT_EQ(all[2].outcome, RunOutcome::kCompleted) << all[2].reason;
}

// A relay that does not close (stuck open, or a board ignoring commands): the
// resistor we connected draws no current.
TEST_F(ScriptedRig, RelayStuckOpenFailsTheRunOnTheCurrentBalance) {
  const std::string rig_path = rig(
      "[[fault]]\nkind = \"stick_relay\"\ntarget = \"relay\"\nat = { value = 0, unit = \"s\" }\nrelay = 1\n"
      "state = \"open\"\n");
  EXPECT_EQ(run(experiment(rig_path, {{2.0, 10.0}})), kExitFailed) << output_;
  const auto all = runs(db_);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kFailed);
  EXPECT_THAT(all[0].reason, HasSubstr("current balance"));
  EXPECT_THAT(all[0].reason, HasSubstr("10 ohm connected"));
  EXPECT_THAT(all[0].reason, HasSubstr("draws no current"));
  ASSERT_TRUE(all[0].duration_s.has_value());
  EXPECT_LT(*all[0].duration_s, 4.0);  // within the debounce of the switch at 2 s
}

TEST_F(ScriptedRig, CyclerIgnoringItsSetPointsFailsTheRun) {
  const std::string rig_path = rig("[[fault]]\nkind = \"ignore_setpoint\"\nat = { value = 0, unit = \"s\" }\n");
  EXPECT_EQ(run(experiment(rig_path)), kExitFailed) << output_;
  const auto all = runs(db_);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kFailed);
  EXPECT_THAT(all[0].reason, HasSubstr("does not follow its set point"));
  EXPECT_THAT(all[0].reason, HasSubstr("20.00 A set"));
}

// A negative pack voltage is never a successful cut-off.
TEST_F(ScriptedRig, NegativePackVoltageFailsTheRunAndIsNoCutoff) {
  const std::string rig_path = rig(
      "[[fault]]\nkind = \"aux_voltage\"\nat = { value = 3, unit = \"s\" }\npack = 1\n"
      "voltage = { value = -0.5, unit = \"V\" }\n");
  EXPECT_EQ(run(experiment(rig_path)), kExitFailed) << output_;
  const auto all = runs(db_);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kFailed);
  EXPECT_THAT(all[0].reason, HasSubstr("pack 1 voltage -0.500 V"));
  EXPECT_FALSE(all[0].cutoff_time_s.has_value());
  EXPECT_TRUE(no_cutoff_event(all[0].id));
}

TEST_F(ScriptedRig, PackVoltageAboveThePackLimitFailsTheRun) {
  const std::string rig_path = rig(
      "[[fault]]\nkind = \"aux_voltage\"\nat = { value = 3, unit = \"s\" }\npack = 2\n"
      "voltage = { value = 30, unit = \"V\" }\n");
  EXPECT_EQ(run(experiment(rig_path)), kExitFailed) << output_;
  const auto all = runs(db_);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kFailed);
  EXPECT_THAT(all[0].reason, HasSubstr("pack 2 voltage 30.000 V"));
}

// Every (6,8) refused: the run ends with that reason instead of replaying a
// profile the cycler is not following.
TEST_F(ScriptedRig, ThrottleStormEndsTheRunWithThatReason) {
  const std::string rig_path = rig("[[fault]]\nkind = \"throttle\"\nat = { value = 3, unit = \"s\" }\n");
  EXPECT_EQ(run(experiment(rig_path)), kExitFailed) << output_;
  const auto all = runs(db_);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kFailed);
  EXPECT_THAT(all[0].reason, HasSubstr("throttle storm"));
  ASSERT_TRUE(all[0].duration_s.has_value());
  EXPECT_LT(*all[0].duration_s, 6.0);  // 10 s planned
}

// A simulator the test started in real time, and the controller pointed at it
// as hardware; the test's own connection is the second client.
class SecondClient : public StateDir {
 protected:
  SecondClient() : stand_(shipped_rig(dir_)) {}

  std::unique_ptr<Child> start(double duration_s) {
    ExperimentSpec spec;
    spec.stand = hardware_stand(stand_.process());
    spec.profile_path = constant_profile(dir_, duration_s, 20.0);
    spec.watchdog_s = 2.0;
    return start_hilstand_run(dir_, dir_.write("experiment.toml", experiment_toml(spec)), db_);
  }
  void wait_until_running(double run_time_s) {
    macnet::ChannelReadings ch;
    ASSERT_TRUE(stand_.wait_channel([&](const auto& c) { return c.stat == 2 && c.test_time_s >= run_time_s; }, 15s, &ch))
        << "Stat " << ch.stat << ", TestTime " << ch.test_time_s;
  }
  // Sends `sp` while hilstand runs (at most `limit`), contending for the
  // channel's 100 ms set-point slots as a rival client would: the cycler takes
  // one set point per 10 of its 10 ms ticks, whoever's comes first. The other
  // client tries every 200 us from just before the next slot opens until it
  // has the slot or hilstand has (a refusal, Result 3, 12 ms on end), then
  // waits for the slot after: a few calls per slot, not a flood. Returns the
  // slots it won.
  int drive_while_running(Child& run, const macnet::SetPoint& sp, std::chrono::milliseconds limit) {
    macnet::ClientOptions o;
    o.reply_timeout = 1000ms;
    macnet::MacNetClient other(transport::make_stream(stand_.cycler_uri()), [] { return Clock::now(); }, o);
    EXPECT_EQ(other.connect().status, transport::IoStatus::kOk);
    const auto deadline = Clock::now() + limit;
    int won = 0;
    bool refused = false;              // this slot has refused us
    Clock::time_point refused_since;   // since then
    while (run.running() && Clock::now() < deadline) {
      const auto r = other.set_direct_output(0, sp);
      const auto now = Clock::now();
      if (r.ok()) {
        ++won;
        refused = false;
        std::this_thread::sleep_until(now + 98ms);  // just before our next slot opens
      } else if (!refused) {
        refused = true;
        refused_since = now;
        std::this_thread::sleep_for(200us);
      } else if (now - refused_since < 12ms) {
        std::this_thread::sleep_for(200us);  // the slot may not have opened yet
      } else {
        refused = false;  // hilstand took this one
        std::this_thread::sleep_until(refused_since + 94ms);
      }
    }
    return won;
  }

  // Whether a rival can win a slot at all depends on where hilstand's 100 ms
  // cadence falls among the cycler's 10 ms ticks, which is set afresh by each
  // run: the rival wins only between the tick a slot opens on and hilstand's
  // own set point, and that gap can be a few hundred microseconds, too short
  // to hit on a loaded machine. So a run in which the rival won fewer than
  // kEnoughSlots slots in 15 s and hilstand went on proves nothing: it is
  // stopped with Ctrl-C (and must stop safely), and a new run, with a new
  // phase, takes its place. kEnoughSlots slots in 15 s are more than
  // max_throttle_rejections (10) in some 10 s, since each slot the rival wins
  // refuses hilstand's set point: a run that goes on past that is a failure.
  // `before` runs once hilstand is running, before the contest. Returns the
  // exit status of the run the rival did contend.
  static constexpr int kEnoughSlots = 20;
  int contend(const macnet::SetPoint& sp, const std::function<void()>& before = {}) {
    std::vector<int> inconclusive;
    for (int attempt = 1; attempt <= 4; ++attempt) {
      auto run = start(30.0);
      wait_until_running(2.0);
      if (before) before();
      const int won = drive_while_running(*run, sp, 15s);
      if (!run->running() || won >= kEnoughSlots) {
        const int status = run->wait(15s);
        output_ = fmt::format("run {}: the rival won {} slots\n{}", attempt, won, run->output());
        return status;
      }
      inconclusive.push_back(won);
      fmt::print("run {}: the rival won {} slots in 15 s, too few to tell; stopping it for a new run\n", attempt, won);
      run->signal(SIGINT);
      const int status = run->wait(15s);
      if (status == kExitFailed) {
        // The run ended on its own as the stop went out: the rival's last
        // slots were enough after all, and the run saw them (its reason is
        // checked by the caller, as for any run that ended by itself).
        output_ = fmt::format("run {}: the rival won {} slots, and the run ended as it was stopped\n{}", attempt, won,
                              run->output());
        return status;
      }
      EXPECT_EQ(status, kExitAborted) << "the rival won " << won << " slots\n" << run->output();
      expect_stand_safe();
    }
    ADD_FAILURE() << "in 4 runs the rival never won enough slots to contend: it won "
                  << ::testing::PrintToString(inconclusive);
    return -1;
  }
  // The reason the last run ended with, every run before it stopped by contend().
  std::string last_reason() {
    const auto all = runs(db_);
    EXPECT_FALSE(all.empty());
    if (all.empty()) return "";
    for (std::size_t k = 0; k + 1 < all.size(); ++k) EXPECT_EQ(all[k].outcome, RunOutcome::kAborted);
    EXPECT_EQ(all.back().outcome, RunOutcome::kFailed);
    return all.back().reason;
  }
  std::string only_reason() {
    const auto all = runs(db_);
    EXPECT_EQ(all.size(), 1u);
    if (all.empty()) return "";
    EXPECT_EQ(all[0].outcome, RunOutcome::kFailed);
    return all[0].reason;
  }
  void expect_stand_safe() {
    const auto ch = stand_.channel();
    EXPECT_NE(ch.stat, 2) << "the channel is still active";
    EXPECT_EQ(stand_.load_current_a(), 0.0);
    EXPECT_THAT(stand_.relays_not_open(), IsEmpty());
  }

  SimStand stand_;
  std::string output_;  // of the run contend() returned the status of
};

TEST_F(SecondClient, SetPointsThatAreNotOursEndTheRunSafely) {
  macnet::SetPoint sp;
  sp.current_a = 5.0;
  sp.mode = macnet::ChannelMode::kDischarge;
  EXPECT_EQ(contend(sp), kExitFailed) << output_;
  EXPECT_THAT(last_reason(), AnyOf(HasSubstr("does not follow its set point"), HasSubstr("throttle storm")));
  expect_stand_safe();
}

TEST_F(SecondClient, ChargingAfterLooseningTheLimitsEndsTheRunSafely) {
  const auto loosen_the_cycler_limits = [&] {
    macnet::ClientOptions o;
    macnet::MacNetClient other(transport::make_stream(stand_.cycler_uri()), [] { return Clock::now(); }, o);
    ASSERT_EQ(other.connect().status, transport::IoStatus::kOk);
    macnet::SafetyLimits loose;
    loose.v_safe_max_v = 100;
    loose.v_safe_min_v = 0;
    loose.i_safe_chg_a = 50;
    loose.i_safe_dis_a = 200;
    loose.p_bat_safe_chg_w = 5000;
    loose.p_bat_safe_dis_w = 5000;
    ASSERT_TRUE(other.set_safety_limits(0, loose).ok());
    other.close();
  };
  macnet::SetPoint sp;
  sp.current_a = 5.0;
  sp.mode = macnet::ChannelMode::kCharge;
  EXPECT_EQ(contend(sp, loosen_the_cycler_limits), kExitFailed) << output_;
  EXPECT_THAT(last_reason(), AnyOf(HasSubstr("charge current"), HasSubstr("does not follow its set point"),
                                   HasSubstr("throttle storm")));
  expect_stand_safe();
}

TEST_F(SecondClient, ARelayWeDidNotCloseEndsTheRunSafely) {
  auto run = start(30.0);
  wait_until_running(2.0);
  // A second connection to the relay board closing relay 3 (1 ohm): 0xA0, channel, state, checksum.
  auto board = transport::make_stream(stand_.process().addresses().relay.front(), transport::SerialSettings{});
  ASSERT_EQ(board->connect(1000ms).status, transport::IoStatus::kOk);
  const std::string close3 = {static_cast<char>(0xA0), 3, 1, static_cast<char>((0xA0 + 3 + 1) & 0xFF)};
  ASSERT_EQ(board->write(close3, 1000ms).status, transport::IoStatus::kOk);
  EXPECT_EQ(run->wait(15s), kExitFailed) << run->output();
  board->close();
  const std::string reason = only_reason();
  EXPECT_THAT(reason, HasSubstr("current balance"));
  EXPECT_THAT(reason, HasSubstr("we did not connect"));
  expect_stand_safe();  // our stop opened every relay of the bank, 3 too
}

TEST_F(SecondClient, RepliesTooSlowToHold10HzEndTheRun) {
  auto run = start(30.0);
  wait_until_running(2.0);
  // Three requests a tick, each 0.25 s late: a tick every 0.75 s, for 15 s.
  stand_.fault({{"Kind", "delay"}, {"Target", "cycler"}, {"Delay_s", 0.25}, {"Duration_s", 15.0}});
  EXPECT_EQ(run->wait(40s), kExitFailed) << run->output();
  EXPECT_THAT(only_reason(), HasSubstr("too slow to hold 10 Hz"));
  expect_stand_safe();
}

}  // namespace
}  // namespace hilstand::e2e
