// The ways a run goes wrong, each on a simulator the test started in real
// time (so the test can see, afterwards, what the controller left on the
// stand): the controller killed, the link dropped, the database full, Ctrl-C
// during a relay switch, an invalid file. Each asserts the outcome, the data,
// and the stand: output off, relays open.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>

#include "e2e_fixture.h"
#include "store/results_store.h"

namespace hilstand::e2e {
namespace {

using ::testing::HasSubstr;
using ::testing::IsEmpty;
using ::testing::MatchesRegex;

constexpr int kExitOk = 0, kExitInvalid = 2, kExitAborted = 3, kExitFailed = 4;

// The rig's watchdog (MacNetDirectModeWD) is 2 s, as shipped, unless a test
// needs it short; the experiment says the same.
class Reliability : public ::testing::Test {
 protected:
  explicit Reliability(double watchdog_s = 2.0)
      : watchdog_s_(watchdog_s), stand_(rig_with_watchdog(dir_, watchdog_s)) {}

  std::string experiment(ExperimentSpec spec) {
    spec.stand = hardware_stand(stand_.process());
    spec.watchdog_s = watchdog_s_;
    return dir_.write("experiment.toml", experiment_toml(spec));
  }
  // Waits until the run has current flowing and `run_time_s` of test time.
  void wait_until_running(double run_time_s) {
    macnet::ChannelReadings ch;
    ASSERT_TRUE(stand_.wait_channel([&](const auto& c) { return c.stat == 2 && c.test_time_s >= run_time_s; }, 15s, &ch))
        << "Stat " << ch.stat << ", TestTime " << ch.test_time_s;
  }
  // What every way out must leave: no current, every relay open.
  void expect_stand_safe() {
    const auto ch = stand_.channel();
    EXPECT_NE(ch.stat, 2) << "the channel is still active";
    EXPECT_EQ(ch.current_a, 0.0);
    EXPECT_EQ(stand_.load_current_a(), 0.0);
    EXPECT_THAT(stand_.relays_not_open(), IsEmpty());
  }

  TempDir dir_;
  double watchdog_s_;
  SimStand stand_;
  std::string db_ = dir_.file("results.db");
};

class ShortWatchdog : public Reliability {
 protected:
  ShortWatchdog() : Reliability(1.0) {}
};

// SIGKILL: nothing in hilstand runs any more. The cycler's watchdog must stop
// the current by itself, and the database must hold the run (interrupted) and
// all but about the last second of its samples.
TEST_F(ShortWatchdog, ControllerKilledTheWatchdogStopsTheCurrentAndTheRunIsInterrupted) {
  ExperimentSpec spec;
  // The guardian leaves the channel to the watchdog (its default, "stop",
  // would suspend it at once: guardian_test.cc).
  spec.safety_extra = "on_controller_loss = \"play_on\"\n";
  spec.profile_path = constant_profile(dir_, 30, 15.0);
  auto run = start_hilstand_run(dir_, experiment(spec), db_, {"--quiet"});
  wait_until_running(3.0);
  const auto before = stand_.channel();
  EXPECT_NEAR(before.current_a, -15.0, 0.1);  // discharging at the set point
  run->signal(SIGKILL);
  const auto killed_at = Clock::now();
  ASSERT_EQ(run->wait(5s), -SIGKILL);

  // Stat 3, RF2 194: suspended by the watchdog on the cycler's own clock.
  macnet::ChannelReadings after;
  ASSERT_TRUE(stand_.wait_channel([](const auto& c) { return c.stat != 2; }, 5s, &after));
  const double suspended_after_s = std::chrono::duration<double>(Clock::now() - killed_at).count();
  EXPECT_EQ(after.stat, 3);
  EXPECT_EQ(after.rf2, 194);
  EXPECT_LE(suspended_after_s, watchdog_s_ + 1.0);  // generous: polling and a loaded machine
  // The test clock froze at the suspension: the last set point plus the watchdog.
  EXPECT_LE(after.test_time_s - before.test_time_s, watchdog_s_ + 0.5);
  EXPECT_EQ(after.current_a, 0.0);
  EXPECT_EQ(stand_.load_current_a(), 0.0);

  // Restart: the next writer marks the run interrupted.
  {
    store::ResultsStore store(db_);
    EXPECT_THAT(store.open_report().interrupted_runs, ::testing::ElementsAre(1));
  }
  const auto all = runs(db_);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kInterrupted);
  // Under 1 s of samples is lost (docs/running.md, "Reliability"; run_store_options
  // commits every 0.5 s of run time for it), counted from the last set point
  // the cycler took, and none is missing before that.
  const double last_s = scalar_double(db_, "SELECT max(time_s) FROM samples");
  const double count = scalar_double(db_, "SELECT count(*) FROM samples");
  const double last_set_point_s = after.test_time_s - watchdog_s_;  // run time of the last (6,8) taken
  EXPECT_GE(last_s, before.test_time_s - 1.0);
  EXPECT_LT(last_set_point_s - last_s, 1.0);
  EXPECT_LE(last_s, last_set_point_s + 0.5);
  EXPECT_NEAR(count, std::round(last_s / 0.1), 0.5);
  RecordProperty("samples_missing_s", std::to_string(last_set_point_s - last_s));
  RecordProperty("watchdog_stop_after_kill_s", std::to_string(suspended_after_s));
}

// A dropped cycler link ends the run by default: failed, the reason naming
// the link, and the stand left safe (the stop reconnects to switch it off).
TEST_F(Reliability, LinkDroppedAbortsSafelyByDefault) {
  ExperimentSpec spec;
  spec.profile_path = constant_profile(dir_, 20, 15.0);
  spec.parasitic = {{1.0, 5.0}};
  auto run = start_hilstand_run(dir_, experiment(spec), db_, {"--quiet"});
  wait_until_running(2.5);
  ASSERT_TRUE(stand_.relay_commanded(2));  // 5 ohm across the string
  stand_.fault({{"Kind", "drop"}, {"Target", "cycler"}, {"Duration_s", 0.3}});
  EXPECT_EQ(run->wait(15s), kExitFailed) << run->output();

  const auto all = runs(db_);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kFailed);
  EXPECT_THAT(all[0].reason, HasSubstr("cycler " + stand_.cycler_uri()));
  EXPECT_THAT(all[0].reason, MatchesRegex(".*(link down|timeout).*"));
  EXPECT_THAT(run->output(), HasSubstr(stand_.cycler_uri()));
  const auto kinds = event_kinds(db_, all[0].id);
  EXPECT_EQ(std::count(kinds.begin(), kinds.end(), "reconnect"), 0);
  EXPECT_LT(*all[0].duration_s, 20.0);
  expect_stand_safe();
}

// With --reconnect the same drop is survived: the run reconnects, resumes,
// records that it did, and completes the profile with the load switched back.
// `found`: what the reconnect event says of the channel when the link was back.
void expect_reconnect_resumes(const TempDir& dir, SimStand& stand, const std::string& file,
                              const std::string& db, double drop_s, const std::string& found) {
  auto run = start_hilstand_run(dir, file, db, {"--quiet", "--reconnect", "3"});
  macnet::ChannelReadings ch;
  ASSERT_TRUE(stand.wait_channel([&](const auto& c) { return c.stat == 2 && c.test_time_s >= 3.0; }, 15s, &ch));
  stand.fault({{"Kind", "drop"}, {"Target", "cycler"}, {"Duration_s", drop_s}});
  EXPECT_EQ(run->wait(30s), kExitOk) << run->output();

  const auto all = runs(db);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kCompleted) << all[0].reason;
  EXPECT_THAT(all[0].reason, HasSubstr("profile done"));
  const auto events = store::ResultsReader(db).query(
      "SELECT time_s, detail FROM events WHERE kind = 'reconnect' AND run_id = " + std::to_string(all[0].id));
  ASSERT_EQ(events.rows.size(), 1u);
  const double reconnect_s = std::get<double>(events.rows[0][0]);
  EXPECT_THAT(std::get<std::string>(events.rows[0][1]), HasSubstr(found));
  EXPECT_THAT(std::get<std::string>(events.rows[0][1]), HasSubstr("resumed at 15.000 A"));
  EXPECT_GT(reconnect_s, 2.5);
  // Current flowed again after the reconnect, through the load switched back in, to the end.
  // To the end (8 s), then the stop's readings (0.9 s: the final sample).
  EXPECT_NEAR(*all[0].duration_s, 8.9, 0.05);
  // (Up to the profile's end: the stop's final sample after it has the output off, the relays open.)
  const std::string after =
      "FROM samples WHERE time_s > " + std::to_string(reconnect_s + 0.5) + " AND time_s <= 8.0 + 1e-6";
  EXPECT_GT(scalar_double(db, "SELECT min(cycler_current_a) " + after), 14.5);
  EXPECT_EQ(scalar_double(db, "SELECT min(relay_closed) " + after), 1.0);
  EXPECT_GE(scalar_double(db, "SELECT count(*) FROM samples"), 75.0);
}

// A short drop: the channel is still active when the link is back.
TEST_F(Reliability, LinkDroppedWithReconnectResumesAndCompletes) {
  ExperimentSpec spec;
  spec.profile_path = constant_profile(dir_, 8, 15.0);
  spec.parasitic = {{1.0, 5.0}};
  expect_reconnect_resumes(dir_, stand_, experiment(spec), db_, 0.3, "the channel was still running");
  expect_stand_safe();
}

// A drop longer than the watchdog: the cycler has suspended the channel
// (Stat 3) by the time the link is back, and the run resumes it (6,4).
TEST_F(ShortWatchdog, LinkDroppedLongerThanTheWatchdogResumesTheSuspendedChannel) {
  ExperimentSpec spec;
  spec.profile_path = constant_profile(dir_, 8, 15.0);
  spec.parasitic = {{1.0, 5.0}};
  expect_reconnect_resumes(dir_, stand_, experiment(spec), db_, 1.3,
                           "the channel was suspended (the cycler's watchdog) and is resumed");
  expect_stand_safe();
}

// A database that cannot grow (RLIMIT_FSIZE on the hilstand process, as
// `ulimit -f` sets it; root ignores chmod): the run stops safely, exit 4, the
// store failure is reported, and the run is never recorded as completed.
TEST_F(Reliability, DatabaseUnwritableMidRunStopsSafelyAndIsNotASuccess) {
  std::uintmax_t initial_bytes = 0;
  {
    store::ResultsStore created(db_);  // the schema, before the limit
  }
  initial_bytes = std::filesystem::file_size(db_);
  ExperimentSpec spec;
  spec.profile_path = constant_profile(dir_, 60, 15.0);
  spec.parasitic = {{1.0, 10.0}};
  // The WAL grows about 35 kB per second of run: full after a few seconds.
  Child::Options limited;
  limited.file_size_limit_bytes = std::max<std::uintmax_t>(initial_bytes, 96 * 1024) + 96 * 1024;
  auto run = start_hilstand_run(dir_, experiment(spec), db_, {"--quiet"}, limited);
  wait_until_running(0.5);
  EXPECT_EQ(run->wait(50s), kExitFailed) << run->output();
  EXPECT_THAT(run->output(), HasSubstr("store"));
  expect_stand_safe();

  const auto all = runs(db_);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_NE(all[0].outcome, RunOutcome::kCompleted);
  // Stopped well before the profile's end.
  EXPECT_LT(scalar_double(db_, "SELECT coalesce(max(time_s), 0) FROM samples"), 50.0);
  {
    store::ResultsStore reopened(db_);  // a run the store could not close is interrupted, never completed
  }
  EXPECT_THAT(runs(db_)[0].outcome, ::testing::AnyOf(RunOutcome::kFailed, RunOutcome::kInterrupted));
}

// Ctrl-C just as the relay closes: the stop comes at the next tick, the
// output goes off and the relays open again.
TEST_F(Reliability, CtrlCDuringARelaySwitchLeavesTheStandSafe) {
  ExperimentSpec spec;
  spec.profile_path = constant_profile(dir_, 20, 15.0);
  spec.parasitic = {{2.0, 1.0}};
  auto run = start_hilstand_run(dir_, experiment(spec), db_, {"--quiet"});
  wait_until_running(1.5);
  const auto deadline = Clock::now() + 5s;
  while (!stand_.relay_commanded(3) && Clock::now() < deadline) std::this_thread::sleep_for(1ms);
  run->signal(SIGINT);
  // A bound against a hang, not a speed limit: under ThreadSanitizer on a
  // loaded machine the stop and its bookkeeping took over 10 s once.
  EXPECT_EQ(run->wait(30s), kExitAborted) << run->output();
  expect_stand_safe();

  const auto all = runs(db_);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kAborted);
  EXPECT_THAT(all[0].reason, HasSubstr("operator stop"));
  const auto switches = store::ResultsReader(db_).query("SELECT time_s, detail FROM events WHERE kind = 'relay_switch'");
  ASSERT_GE(switches.rows.size(), 1u);
  EXPECT_NEAR(std::get<double>(switches.rows[0][0]), 2.0, 1e-9);
  EXPECT_THAT(std::get<std::string>(switches.rows[0][1]), HasSubstr("1 ohm"));
  // Stopped within about a tick of the switch: the run's last tick is before
  // 3 s, and the stop's final sample 0.9 s after it (its 8 readings and one to settle).
  const auto last_two = store::ResultsReader(db_).query("SELECT time_s FROM samples ORDER BY time_s DESC LIMIT 2");
  ASSERT_EQ(last_two.rows.size(), 2u);
  const double last_tick_s = std::get<double>(last_two.rows[1][0]);
  EXPECT_LT(last_tick_s, 3.0);
  EXPECT_NEAR(*all[0].duration_s, last_tick_s + 0.9, 1e-6);
}

// An invalid file: exit 2 with every problem named, no database, and the
// stand never touched (no (6,7): the channel never ran a test; no relay moved).
TEST_F(Reliability, InvalidExperimentWritesNothingAndEnergisesNothing) {
  ExperimentSpec spec;
  spec.profile_path = constant_profile(dir_, 10, 15.0);
  spec.parasitic = {{12.0, 5.0}};              // after the profile ends
  spec.extra = "[metadata]\noperator = \"e2e\"\n[bogus]\nkey = 1\n";  // an unknown table
  const std::string file = experiment(spec);
  auto run = start_hilstand_run(dir_, file, db_);
  EXPECT_EQ(run->wait(10s), kExitInvalid) << run->output();
  EXPECT_THAT(run->output(), HasSubstr("experiment.toml:"));
  EXPECT_THAT(run->output(), HasSubstr("bogus"));
  EXPECT_THAT(run->output(), HasSubstr("parasitic"));
  EXPECT_FALSE(std::filesystem::exists(db_));

  const auto ch = stand_.channel();
  EXPECT_EQ(ch.stat, 0);
  EXPECT_EQ(ch.test_time_s, 0.0);
  EXPECT_EQ(ch.capacity_ah, 0.0);
  EXPECT_THAT(stand_.relays_not_open(), IsEmpty());
}

}  // namespace
}  // namespace hilstand::e2e
