// After a crash the stand can be used again, and a hardware stand never waits
// for the prognoser. Each test starts hilstand-sim in real time and points the
// experiment at it as hardware, so `hilstand run` treats it as it would a
// cycler in a lab: leftovers of an earlier controller (a channel suspended by
// the watchdog after a SIGKILL, a test another connection left active, a test
// that completed) must be cleared by preparation, recorded, and the run must
// complete; and a failure after the run row exists ends that run `failed`.

#include <gmock/gmock.h>
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <sstream>

#include "e2e_fixture.h"
#include "store/results_store.h"

namespace hilstand::e2e {
namespace {

using ::testing::HasSubstr;

constexpr int kExitOk = 0, kExitFailed = 4, kExitUnsafe = 5;

std::vector<std::string> event_texts(const std::string& db, std::int64_t run_id, const std::string& kind) {
  const auto r = store::ResultsReader(db).query("SELECT detail FROM events WHERE run_id = " + std::to_string(run_id) +
                                                " AND kind = '" + kind + "' ORDER BY time_s, rowid");
  std::vector<std::string> texts;
  for (const auto& row : r.rows) texts.push_back(std::get<std::string>(row[0]));
  return texts;
}

std::string joined(const std::vector<std::string>& lines) {
  std::string out;
  for (const auto& l : lines) out += l + "\n";
  return out;
}

class Recovery : public ::testing::Test {
 protected:
  explicit Recovery(double watchdog_s = 1.0) : watchdog_s_(watchdog_s), stand_(rig_with_watchdog(dir_, watchdog_s)) {}

  std::string experiment(ExperimentSpec spec, const std::string& file = "experiment.toml") {
    spec.stand = hardware_stand(stand_.process());
    spec.watchdog_s = watchdog_s_;
    return dir_.write(file, experiment_toml(spec));
  }
  std::string short_experiment(double duration_s) {
    ExperimentSpec spec;
    spec.profile_path = constant_profile(dir_, duration_s, 10.0);
    return experiment(spec);
  }
  // A second controller's MacNet connection, as another program on the lab
  // network would have.
  std::unique_ptr<macnet::MacNetClient> other_connection() {
    macnet::ClientOptions o;
    o.reply_timeout = 1000ms;
    o.reconnect.max_attempts = 4;
    return std::make_unique<macnet::MacNetClient>(transport::make_stream(stand_.cycler_uri()),
                                                  [] { return Clock::now(); }, o);
  }
  void expect_completed_after_finding(const std::string& found) {
    const auto all = runs(db_);
    ASSERT_FALSE(all.empty());
    const auto& last = all.back();
    EXPECT_EQ(last.outcome, RunOutcome::kCompleted) << last.reason;
    EXPECT_THAT(joined(event_texts(db_, last.id, "info")), HasSubstr(found));
    const auto ch = stand_.channel();
    EXPECT_NE(ch.stat, 2);
    EXPECT_EQ(ch.current_a, 0.0);
  }

  TempDir dir_;
  double watchdog_s_;
  SimStand stand_;
  std::string db_ = dir_.file("results.db");
};

// The next run after a SIGKILL: the watchdog has suspended the channel (Stat
// 3, RF2 194), which (6,7) refuses with Result 2. Preparation resets it.
TEST_F(Recovery, TheRunAfterASigkillStartsOnTheSuspendedChannelAndCompletes) {
  ExperimentSpec spec;
  spec.safety_extra = "on_controller_loss = \"play_on\"\n";  // the channel left to the watchdog
  spec.profile_path = constant_profile(dir_, 30, 15.0);
  auto first = start_hilstand_run(dir_, experiment(spec), db_, {"--quiet"}, {}, "first.log");
  ASSERT_TRUE(stand_.wait_channel([](const auto& c) { return c.stat == 2 && c.test_time_s >= 2.0; }, 15s));
  first->signal(SIGKILL);
  ASSERT_EQ(first->wait(5s), -SIGKILL);
  macnet::ChannelReadings left;
  ASSERT_TRUE(stand_.wait_channel([](const auto& c) { return c.stat == 3; }, 5s, &left));
  ASSERT_EQ(left.rf2, 194);  // suspended by the watchdog

  auto second = start_hilstand_run(dir_, short_experiment(3), db_, {"--quiet"}, {}, "second.log");
  EXPECT_EQ(second->wait(30s), kExitOk) << second->output();
  EXPECT_THAT(second->output(), HasSubstr("marked interrupted"));
  const auto all = runs(db_);
  ASSERT_EQ(all.size(), 2u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kInterrupted);
  expect_completed_after_finding("found channel 1 suspended (Stat 3, RF1 30, RF2 194");
  EXPECT_EQ(scalar_double(db_, "SELECT count(*) FROM samples WHERE run_id = 2"), 31.0);  // and the final one
}

// A test another connection started and left running: suspended, reset, and
// the run goes ahead on a channel that is ours.
class RecoveryLongWatchdog : public Recovery {
 protected:
  RecoveryLongWatchdog() : Recovery(5.0) {}
};

TEST_F(RecoveryLongWatchdog, AChannelLeftActiveByAnotherConnectionIsStoppedResetAndUsed) {
  auto other = other_connection();
  macnet::DirectModeStart start;
  start.test_name = "someone-else";
  start.current_a = 2.0;
  start.mode = macnet::ChannelMode::kDischarge;
  ASSERT_TRUE(other->start_direct_mode(0, start).ok());
  ASSERT_EQ(stand_.channel().stat, 2);
  other->close();

  auto run = start_hilstand_run(dir_, short_experiment(3), db_, {"--quiet"});
  EXPECT_EQ(run->wait(30s), kExitOk) << run->output();
  expect_completed_after_finding("found channel 1 active (Stat 2");
  EXPECT_THAT(joined(event_texts(db_, 1, "info")), HasSubstr("suspended (6,3), reset (6,5)"));
}

// A test that ended on the cycler's own limit (Stat 4): reset, recorded, used.
TEST_F(Recovery, ACompletedChannelIsResetRecordedAndUsed) {
  auto other = other_connection();
  macnet::SafetyLimits limits;  // a minimum voltage above the packs': the cycler ends the test at once
  limits.v_safe_max_v = 100;
  limits.v_safe_min_v = 90;
  limits.i_safe_chg_a = 1;
  limits.i_safe_dis_a = 10;
  limits.p_bat_safe_chg_w = 100;
  limits.p_bat_safe_dis_w = 1000;
  ASSERT_TRUE(other->set_safety_limits(0, limits).ok());
  macnet::DirectModeStart start;
  start.test_name = "ended";
  start.current_a = 1.0;
  start.mode = macnet::ChannelMode::kDischarge;
  ASSERT_TRUE(other->start_direct_mode(0, start).ok());
  other->close();
  macnet::ChannelReadings ended;
  ASSERT_TRUE(stand_.wait_channel([](const auto& c) { return c.stat == 4; }, 5s, &ended)) << "Stat " << ended.stat;

  auto run = start_hilstand_run(dir_, short_experiment(3), db_, {"--quiet"});
  EXPECT_EQ(run->wait(30s), kExitOk) << run->output();
  expect_completed_after_finding("found channel 1 completed (Stat 4");
}

// A hardware stand is real time whatever the flags say: without --real-time,
// predictions that take longer than the watchdog (one due every second) run on
// the worker thread, so every tick still goes out and the run completes.
// Inline, each one held the loop past the 1 s watchdog and the run failed.
// The sampled demands per prediction make it slow for real: 150 000, about
// 1.6 s in a Release build (10.5 us a sample, hilstand-bench-prognosis); the
// sanitizers slow the batch kernel by about 4 (AddressSanitizer) and 30
// (ThreadSanitizer) times, so those builds take fewer for about as long.
#if defined(HILSTAND_TSAN)
constexpr int kSlowPredictionSamples = 10'000;
#elif defined(__SANITIZE_ADDRESS__)
constexpr int kSlowPredictionSamples = 40'000;
#else
constexpr int kSlowPredictionSamples = 150'000;
#endif
TEST_F(Recovery, SlowPredictionsOnAHardwareStandNeverHoldTheLoop) {
  ExperimentSpec spec;
  spec.profile_path = constant_profile(dir_, 8, 10.0);
  std::string text = experiment_toml([&] {
    spec.stand = hardware_stand(stand_.process());
    spec.watchdog_s = watchdog_s_;
    return spec;
  }());
  const std::string interval = "prediction_interval = { value = 30,";
  ASSERT_NE(text.find(interval), std::string::npos);
  text.replace(text.find(interval), interval.size(), "prediction_interval = { value = 1,");
  text.replace(text.find("[prognoser]\n"), 12,
               fmt::format("[prognoser]\ncompletion_samples = {}\n", kSlowPredictionSamples));
  const std::string file = dir_.write("experiment.toml", text);

  auto run = start_hilstand_run(dir_, file, db_, {"--quiet"});  // no --real-time
  EXPECT_EQ(run->wait(90s), kExitOk) << run->output();  // the 8 s run, then the prediction in flight
  const auto all = runs(db_);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kCompleted) << all[0].reason;
  EXPECT_EQ(scalar_double(db_, "SELECT count(*) FROM samples"), 81.0);  // and the final one
  // Completed means every (6,8) was taken: a watchdog suspension would have
  // ended the run at the next set point (Result 4, direct mode not active).
  // The lateness summary is recorded for real-time runs; its worst tick stayed
  // far from the time a prediction took.
  const std::string lateness = joined(event_texts(db_, 1, "info"));
  std::smatch worst;
  ASSERT_TRUE(std::regex_search(lateness, worst, std::regex("worst ([0-9.]+) ms"))) << lateness;
  EXPECT_LT(std::stod(worst[1]), 1000.0) << lateness;  // under the watchdog
  EXPECT_GE(scalar_double(db_, "SELECT count(*) FROM predictions"), 1.0);
  // And the predictions were slow: one due every second found the last still running.
  EXPECT_THAT(joined(event_texts(db_, 1, "info")) + joined(event_texts(db_, 1, "error")),
              HasSubstr("prediction(s) skipped"));
}

// A failure after the run row exists: the second experiment models three
// packs, which the stand (three auxiliary inputs: two pack voltages and the
// current) cannot measure; that is found when the runner prepares the stand,
// after the run row was written. (Until schema version 7 this test removed the
// flight plan mid-campaign; a run now predicts with the plan as validated and
// stored, so that is no longer a failure: see the test below.) That run ends
// `failed` with the reason, and the exit is 4, not 2 (2 means nothing was written).
TEST_F(Recovery, AFailureAfterTheRunRowExistsMarksTheRunFailedAndExits4) {
  ExperimentSpec one;
  one.name = "one";
  one.profile_path = constant_profile(dir_, 4, 10.0);
  experiment(one, "one.toml");
  ExperimentSpec two = one;
  two.name = "two";
  std::string text = experiment_toml([&] {
    two.stand = hardware_stand(stand_.process());
    two.watchdog_s = watchdog_s_;
    return two;
  }());
  text += "\n[[battery.pack]]\nfile = \"";
  text += source("profiles/batteries/edge540-pack.toml");
  text += "\"\n";
  dir_.write("two.toml", text);
  const std::string campaign =
      dir_.write("campaign.toml", "[campaign]\nname = \"gone\"\nexperiments = [\"one.toml\", \"two.toml\"]\n");

  auto run = start_hilstand_run(dir_, campaign, db_, {"--quiet"});
  ASSERT_TRUE(stand_.wait_channel([](const auto& c) { return c.stat == 2 && c.test_time_s >= 1.0; }, 15s))
      << run->output();
  EXPECT_EQ(run->wait(40s), kExitFailed) << run->output();
  const auto all = runs(db_);
  ASSERT_EQ(all.size(), 2u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kCompleted) << all[0].reason;
  EXPECT_EQ(all[1].name, "two");
  EXPECT_EQ(all[1].outcome, RunOutcome::kFailed);
  EXPECT_THAT(all[1].reason, HasSubstr("auxiliary inputs"));
  EXPECT_THAT(run->output(), ::testing::Not(HasSubstr("marked interrupted")));
  {
    store::ResultsStore reopened(db_);
    EXPECT_TRUE(reopened.open_report().interrupted_runs.empty());  // no run was left open
  }
  const auto ch = stand_.channel();
  EXPECT_NE(ch.stat, 2);
  EXPECT_THAT(stand_.relays_not_open(), ::testing::IsEmpty());
}

// A file the campaign validated is not read again: the second experiment's
// flight plan removed while the first runs, the second predicts with the plan
// as it was validated, which is what its run stores (schema version 7).
TEST_F(Recovery, AFlightPlanRemovedAfterValidationIsNotReadAgainTheRunUsesTheCopyItStored) {
  const std::string plan_copy = dir_.file("flight-plan.toml");
  std::string plan_text = read_text(source("profiles/flightplans/edge540-sample.toml"));
  plan_text = std::regex_replace(plan_text, std::regex("\"\\.\\./aircraft/"), "\"" + source("profiles/aircraft/"));
  dir_.write("flight-plan.toml", plan_text);
  ExperimentSpec one;
  one.name = "one";
  one.profile_path = constant_profile(dir_, 4, 10.0);
  experiment(one, "one.toml");
  ExperimentSpec two = one;
  two.name = "two";
  std::string text = experiment_toml([&] {
    two.stand = hardware_stand(stand_.process());
    two.watchdog_s = watchdog_s_;
    return two;
  }());
  const std::string plan = source("profiles/flightplans/edge540-sample.toml");
  ASSERT_NE(text.find(plan), std::string::npos);
  text.replace(text.find(plan), plan.size(), plan_copy);
  dir_.write("two.toml", text);
  const std::string campaign =
      dir_.write("campaign.toml", "[campaign]\nname = \"gone\"\nexperiments = [\"one.toml\", \"two.toml\"]\n");

  auto run = start_hilstand_run(dir_, campaign, db_, {"--quiet"});
  ASSERT_TRUE(stand_.wait_channel([](const auto& c) { return c.stat == 2 && c.test_time_s >= 1.0; }, 15s))
      << run->output();
  fs::remove(plan_copy);  // run one is under way: the campaign validated long ago
  EXPECT_EQ(run->wait(40s), kExitOk) << run->output();
  const auto all = runs(db_);
  ASSERT_EQ(all.size(), 2u);
  EXPECT_EQ(all[1].name, "two");
  EXPECT_EQ(all[1].outcome, RunOutcome::kCompleted) << all[1].reason;
  store::ResultsReader reader(db_);
  bool stored = false;
  for (const auto& in : reader.run_inputs(2)) {
    if (in.file.role == InputRole::kFlightPlan) {
      EXPECT_EQ(in.file.path, plan_copy);
      EXPECT_EQ(in.file.content, plan_text);
      stored = true;
    }
  }
  EXPECT_TRUE(stored);
}

// The children of `parent` (by the ppid field of /proc/PID/stat).
std::vector<pid_t> children_of(pid_t parent) {
  std::vector<pid_t> out;
  for (const auto& entry : fs::directory_iterator("/proc")) {
    const std::string name = entry.path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    const std::string stat = read_text(entry.path().string() + "/stat");
    const auto close = stat.rfind(')');
    if (close == std::string::npos) continue;
    std::istringstream rest(stat.substr(close + 1));
    std::string state;
    pid_t ppid = 0;
    rest >> state >> ppid;
    if (ppid == parent) out.push_back(static_cast<pid_t>(std::stoi(name)));
  }
  return out;
}

// The simulated rig's hilstand-sim (started by hilstand itself) dies mid-run:
// the run fails safely and its reason says the simulator had exited, not just
// that the link went down.
TEST_F(Recovery, TheSimulatorDyingMidRunFailsTheRunSayingSo) {
  ExperimentSpec spec;
  spec.profile_path = constant_profile(dir_, 30, 10.0);
  spec.stand = "rig = \"" + dir_.file("rig.toml") + "\"\nchannel = 1\n";
  spec.watchdog_s = watchdog_s_;
  const std::string file = dir_.write("sim-experiment.toml", experiment_toml(spec));
  auto run = start_hilstand_run(dir_, file, db_, {"--quiet", "--real-time"});
  // Its own simulator, found among hilstand's children once samples flow.
  pid_t sim = 0;
  double samples = 0;
  for (int i = 0; i < 1500 && (sim == 0 || samples < 10); ++i) {
    std::this_thread::sleep_for(10ms);
    for (pid_t child : children_of(run->pid())) {
      if (read_text("/proc/" + std::to_string(child) + "/cmdline").find("hilstand-sim") != std::string::npos) {
        sim = child;
      }
    }
    try {
      const double n = fs::exists(db_) ? scalar_double(db_, "SELECT count(*) FROM samples") : 0.0;
      samples = std::isnan(n) ? 0.0 : n;
    } catch (const std::exception&) {
      // The store is still creating the file.
    }
  }
  ASSERT_NE(sim, 0) << run->output();
  ASSERT_GE(samples, 10.0) << run->output();
  ASSERT_EQ(::kill(sim, SIGKILL), 0);
  // Failed, or unsafe_stop (5) when the stop could not show the stand safe:
  // with the simulator gone, it cannot.
  EXPECT_THAT(run->wait(30s), ::testing::AnyOf(kExitFailed, kExitUnsafe)) << run->output();
  const auto all = runs(db_);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_THAT(all[0].outcome, ::testing::AnyOf(RunOutcome::kFailed, RunOutcome::kUnsafeStop));
  EXPECT_THAT(all[0].reason, HasSubstr("hilstand-sim had exited (status -9)"));
}

}  // namespace
}  // namespace hilstand::e2e
