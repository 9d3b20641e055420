// The guardian (drivers/guard) end to end: `hilstand run` on a simulator the
// test started in real time (it outlives the controller, as a stand does), a
// resistor across the string, and the simulator's own view of its relays.
// SIGKILL the controller: the guardian opens every relay within 0.5 s and the
// next `hilstand runs` shows what it did. Kill the guardian: the controller
// stops the run safely. And every stop's record ends with the safe state.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <optional>

#include "support/proc_stat.h"
#include "support/shell_command.h"

#include "e2e_fixture.h"

namespace hilstand::e2e {
namespace {

using ::testing::HasSubstr;
using ::testing::IsEmpty;
using ::testing::StartsWith;
using testing::children_named;

constexpr int kExitOk = 0, kExitAborted = 3, kExitFailed = 4;

// After a kill at `killed_at`: polls the simulator until it holds every relay
// open (3 s at most), expects that within 0.5 s, and returns the seconds it took.
double expect_relays_open_soon(SimStand& stand, Clock::time_point killed_at) {
  std::vector<int> closed = {0};
  while (!closed.empty() && Clock::now() - killed_at < 3s) closed = stand.relays_not_open();
  const double open_after_s = std::chrono::duration<double>(Clock::now() - killed_at).count();
  EXPECT_THAT(closed, IsEmpty());
  EXPECT_LE(open_after_s, 0.5);
  return open_after_s;
}

// The one guardian `run` started (-1 when there is none or more than one).
pid_t guardian_of(const Child& run) {
  std::vector<pid_t> g;
  for (const auto deadline = Clock::now() + 5s; g.empty() && Clock::now() < deadline;) {
    g = children_named(run.pid(), "hilstand-guard");
    if (g.empty()) std::this_thread::sleep_for(10ms);
  }
  return g.size() == 1 ? g[0] : -1;
}

// Whether a guardian's record (guardian-<run>.txt, written whole and renamed
// into place) appears in `dir` within `timeout`.
bool guardian_record_appears(const std::string& dir, std::chrono::milliseconds timeout) {
  for (const auto deadline = Clock::now() + timeout; Clock::now() < deadline; std::this_thread::sleep_for(10ms)) {
    std::error_code ec;
    for (const auto& f : fs::directory_iterator(dir, ec)) {
      const std::string name = f.path().filename().string();
      if (name.starts_with("guardian-") && name.ends_with(".txt")) return true;
    }
  }
  return false;
}

class Guardian : public ::testing::Test {
 protected:
  Guardian() : stand_(rig_with_watchdog(dir_, 2.0)) {}

  std::string experiment(ExperimentSpec spec) {
    spec.stand = hardware_stand(stand_.process());
    spec.watchdog_s = 2.0;
    return dir_.write("experiment.toml", experiment_toml(spec));
  }
  // The run has current flowing, `run_time_s` of test time, and relay 2 (5 ohm) closed.
  void wait_until_loaded(double run_time_s) {
    macnet::ChannelReadings ch;
    ASSERT_TRUE(stand_.wait_channel([&](const auto& c) { return c.stat == 2 && c.test_time_s >= run_time_s; }, 15s, &ch))
        << "Stat " << ch.stat << ", TestTime " << ch.test_time_s;
    // The relay was commanded at 1 s of run time; under a loaded sanitizer build the
    // simulator may take a tick longer to show it across the string: waited for.
    macnet::Json across_ohm;
    for (const auto deadline = Clock::now() + 5s; Clock::now() < deadline; std::this_thread::sleep_for(10ms)) {
      across_ohm = stand_.state()["Channels"][0]["ParasiticResistance_ohm"];
      if (stand_.relay_commanded(2) && across_ohm.is_number()) break;
    }
    ASSERT_TRUE(stand_.relay_commanded(2));
    ASSERT_TRUE(across_ohm.is_number()) << "no resistor across the string";
    ASSERT_NEAR(across_ohm.get<double>(), 5.0, 0.05);
  }
  // The last sample and the last event of run `id`.
  void expect_record_ends_safe(std::int64_t id) {
    const std::string run = std::to_string(id);
    const auto last = store::ResultsReader(db_).query(
        "SELECT relay_closed, battery_current_a, cycler_current_a, set_current_a FROM samples WHERE run_id = " + run +
        " ORDER BY time_s DESC LIMIT 1");
    ASSERT_EQ(last.rows.size(), 1u);
    EXPECT_EQ(std::get<std::int64_t>(last.rows[0][0]), 0) << "the last sample shows a relay closed";
    EXPECT_NEAR(std::get<double>(last.rows[0][1]), 0.0, 0.2) << "current through the string in the last sample";
    EXPECT_NEAR(std::get<double>(last.rows[0][2]), 0.0, 0.2);
    EXPECT_EQ(std::get<double>(last.rows[0][3]), 0.0);
    const auto ev = store::ResultsReader(db_).query("SELECT kind, detail FROM events WHERE run_id = " + run +
                                                    " ORDER BY time_s DESC, rowid DESC LIMIT 1");
    ASSERT_EQ(ev.rows.size(), 1u);
    EXPECT_EQ(std::get<std::string>(ev.rows[0][0]), "state_change");
    EXPECT_THAT(std::get<std::string>(ev.rows[0][1]), StartsWith("safe: output off, relays open"));
    // The final sample comes after the last event of the stop, not before it.
    const double last_sample_s = scalar_double(db_, "SELECT max(time_s) FROM samples WHERE run_id = " + run);
    const double stopping_s =
        scalar_double(db_, "SELECT max(time_s) FROM events WHERE detail LIKE 'stopping:%' AND run_id = " + run);
    EXPECT_GE(last_sample_s, stopping_s);
  }

  TempDir dir_;
  SimStand stand_;
  std::string db_ = dir_.file("results.db");
};

TEST_F(Guardian, ControllerKilledWithAResistorConnectedTheGuardianOpensTheRelaysWithinHalfASecond) {
  ExperimentSpec spec;
  spec.profile_path = constant_profile(dir_, 30, 15.0);
  spec.parasitic = {{1.0, 5.0}};
  auto run = start_hilstand_run(dir_, experiment(spec), db_, {"--quiet"});
  wait_until_loaded(2.0);
  ASSERT_GT(guardian_of(*run), 0) << run->output();
  run->signal(SIGKILL);
  const auto killed_at = Clock::now();
  const double open_after_s = expect_relays_open_soon(stand_, killed_at);
  RecordProperty("relays_open_after_kill_s", std::to_string(open_after_s));
  ASSERT_EQ(run->wait(5s), -SIGKILL);
  // The pack's parasitic current stops with them (and the cycler's, with
  // on_controller_loss = "stop" by default, at once rather than at the watchdog).
  macnet::ChannelReadings ch;
  EXPECT_TRUE(stand_.wait_channel([](const auto& c) { return c.stat != 2; }, 2s, &ch));
  EXPECT_EQ(stand_.load_current_a(), 0.0);

  // What it did is where `hilstand runs` and the next run see it. The guardian
  // writes its record after it has opened the relays and suspended the channel
  // (a loaded sanitizer build takes a while over that): waited for, with a deadline.
  const auto records = dir_.file("results.db.guardian");
  ASSERT_TRUE(guardian_record_appears(records, 5s)) << "no guardian-<run>.txt in " << records;
  const auto listed = testing::run_shell(binary("hilstand") + " runs --db " + db_);
  EXPECT_EQ(listed.status, 0) << listed.output;
  EXPECT_THAT(listed.output, HasSubstr("guardian: run 1 on cycler " + stand_.cycler_uri() + " channel 1"));
  EXPECT_THAT(listed.output, HasSubstr("commanded relays 1,2,3 open"));
  EXPECT_THAT(listed.output, HasSubstr("suspended cycler channel 1"));
  EXPECT_THAT(listed.output, ::testing::Not(HasSubstr("NOT every command")));

  // The next run into the database says it once, and marks it reported.
  ExperimentSpec next;
  next.profile_path = constant_profile(dir_, 1, 5.0);
  auto again = start_hilstand_run(dir_, experiment(next), db_, {"--quiet"}, {}, "again.log");
  EXPECT_EQ(again->wait(30s), kExitOk) << again->output();
  EXPECT_THAT(again->output(), HasSubstr("hilstand: guardian: run 1 on cycler"));
  EXPECT_THAT(again->output(), HasSubstr("marked interrupted"));
  std::size_t seen = 0;
  for (const auto& f : fs::directory_iterator(records)) seen += f.path().string().ends_with(".seen.txt");
  EXPECT_EQ(seen, 1u);
}

// The guardian killed: the controller sees it within a tick or so and stops
// the run itself, safely, saying why.
TEST_F(Guardian, GuardianKilledTheControllerStopsTheRunSafely) {
  ExperimentSpec spec;
  spec.profile_path = constant_profile(dir_, 30, 15.0);
  spec.parasitic = {{1.0, 5.0}};
  auto run = start_hilstand_run(dir_, experiment(spec), db_, {"--quiet"});
  wait_until_loaded(2.0);
  const pid_t guardian = guardian_of(*run);
  ASSERT_GT(guardian, 0) << run->output();
  ::kill(guardian, SIGKILL);
  EXPECT_EQ(run->wait(15s), kExitFailed) << run->output();
  const auto all = runs(db_);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kFailed);
  EXPECT_THAT(all[0].reason, HasSubstr("guardian"));
  EXPECT_THAT(stand_.relays_not_open(), IsEmpty());
  EXPECT_EQ(stand_.load_current_a(), 0.0);
  EXPECT_NE(stand_.channel().stat, 2);
  expect_record_ends_safe(all[0].id);
}

// Ctrl-C with a resistor connected: the last sample shows the output off and
// the relays open, and the last event says the stand is safe.
TEST_F(Guardian, AnOperatorStopEndsTheRecordWithTheSafeState) {
  ExperimentSpec spec;
  spec.profile_path = constant_profile(dir_, 30, 15.0);
  spec.parasitic = {{1.0, 5.0}};
  auto run = start_hilstand_run(dir_, experiment(spec), db_, {"--quiet"});
  wait_until_loaded(2.0);
  run->signal(SIGINT);
  EXPECT_EQ(run->wait(15s), kExitAborted) << run->output();
  const auto all = runs(db_);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kAborted);
  expect_record_ends_safe(all[0].id);
  // The guardian was told the stop was safe: it recorded nothing.
  EXPECT_FALSE(fs::exists(dir_.file("results.db.guardian")));
}

// The end of the profile, the resistor still scheduled: the same last rows.
TEST_F(Guardian, TheEndOfTheProfileEndsTheRecordWithTheSafeState) {
  ExperimentSpec spec;
  spec.profile_path = constant_profile(dir_, 3, 15.0);
  spec.parasitic = {{1.0, 5.0}};
  auto run = start_hilstand_run(dir_, experiment(spec), db_, {"--quiet"});
  EXPECT_EQ(run->wait(30s), kExitOk) << run->output();
  const auto all = runs(db_);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kCompleted);
  expect_record_ends_safe(all[0].id);
  EXPECT_FALSE(fs::exists(dir_.file("results.db.guardian")));
}

// Waveform mode: the cycler plays on without its controller by design. What
// the guardian does to it is the experiment's choice; the relays open either way.
class GuardianWaveform : public ::testing::Test {
 protected:
  GuardianWaveform() : stand_(rig_with_watchdog(dir_, 2.0), {"--maccor-dir", maccor()}) {}
  std::string maccor() {
    fs::create_directories(dir_.file("maccor"));
    return dir_.file("maccor");
  }
  // Killed at 2 s of a 20 s waveform with 5 ohm across from 1 s.
  void kill_during_waveform(const std::string& safety_extra) {
    ExperimentSpec spec;
    spec.stand = "waveform_dir = \"maccor\"\n" + hardware_stand(stand_.process());
    spec.profile_path = constant_profile(dir_, 20, 15.0);
    spec.parasitic = {{1.0, 5.0}};
    spec.watchdog_s = 2.0;
    spec.profile_mode = "waveform";
    spec.safety_extra = safety_extra;
    auto run = start_hilstand_run(dir_, dir_.write("waveform.toml", experiment_toml(spec)), db_, {"--quiet"});
    ASSERT_TRUE(stand_.wait_channel([](const auto& c) { return c.stat == 2 && c.test_time_s >= 2.0; }, 15s))
        << run->output();
    ASSERT_TRUE(stand_.relay_commanded(2)) << run->output();
    run->signal(SIGKILL);
    killed_at_ = Clock::now();
    ASSERT_EQ(run->wait(5s), -SIGKILL);
    expect_relays_open_soon(stand_, killed_at_);
  }

  TempDir dir_;
  SimStand stand_;
  std::string db_ = dir_.file("results.db");
  Clock::time_point killed_at_;
};

TEST_F(GuardianWaveform, ByDefaultTheGuardianStopsTheChannel) {
  kill_during_waveform("");
  macnet::ChannelReadings ch;
  EXPECT_TRUE(stand_.wait_channel([](const auto& c) { return c.stat != 2; }, 1s, &ch)) << "Stat " << ch.stat;
  EXPECT_EQ(ch.current_a, 0.0);
  const auto settings = store::ResultsReader(db_).query(
      "SELECT json_extract(settings_json, '$.safety.on_controller_loss') FROM runs WHERE id = 1");
  ASSERT_EQ(settings.rows.size(), 1u);
  EXPECT_EQ(std::get<std::string>(settings.rows[0][0]), "stop");
}

TEST_F(GuardianWaveform, WithPlayOnTheWaveformPlaysOn) {
  kill_during_waveform("on_controller_loss = \"play_on\"\n");
  // Still playing past the 2 s watchdog (which a waveform ignores), its test
  // time moving, no resistor across.
  macnet::ChannelReadings ch;
  ASSERT_TRUE(stand_.wait_channel([](const auto& c) { return c.stat != 2 || c.test_time_s >= 5.0; }, 10s, &ch));
  EXPECT_EQ(ch.stat, 2);
  EXPECT_NEAR(ch.current_a, -15.0, 0.2);
  EXPECT_NEAR(stand_.load_current_a(), 15.0, 0.2);  // the cycler's load: the waveform's 15 A
  EXPECT_TRUE(stand_.state()["Channels"][0]["ParasiticResistance_ohm"].is_null()) << "a resistor is still across";
  const auto settings = store::ResultsReader(db_).query(
      "SELECT json_extract(settings_json, '$.safety.on_controller_loss') FROM runs WHERE id = 1");
  ASSERT_EQ(settings.rows.size(), 1u);
  EXPECT_EQ(std::get<std::string>(settings.rows[0][0]), "play_on");
  const auto listed = testing::run_shell(binary("hilstand") + " runs --db " + db_);
  EXPECT_THAT(listed.output, HasSubstr("left the cycler channel playing"));
}

// The electronic load as the parasitic load: the guardian holds its own SCPI
// link to the load and switches its input off when the controller dies, well
// before the load's own 3 s host-loss watchdog would.
class GuardianEload : public ::testing::Test {
 protected:
  GuardianEload() : stand_(eload_rig(), {"--eload-listen", "127.0.0.1:0"}) {}
  std::string eload_rig() { return dir_.write("rig.toml", shipped_rig_text("edge540-eload-stand.toml")); }
  std::string eload_uri() const {
    for (const auto& [channel, uri] : stand_.process().addresses().eload) {
      if (channel == 1) return uri;
    }
    return {};
  }
  std::optional<double> across_ohm() {
    const auto r = stand_.state()["Channels"][0]["ParasiticResistance_ohm"];
    return r.is_number() ? std::optional<double>(r.get<double>()) : std::nullopt;
  }

  TempDir dir_;
  SimStand stand_;
  std::string db_ = dir_.file("results.db");
};

TEST_F(GuardianEload, ControllerKilledWithTheLoadDrawingTheGuardianSwitchesItsInputOffWithinHalfASecond) {
  ASSERT_FALSE(eload_uri().empty()) << "hilstand-sim announced no electronic load";
  ExperimentSpec spec;
  spec.stand = "cycler = \"" + stand_.cycler_uri() + "\"\nchannel = 1\nload = \"eload\"\neload_uri = \"" + eload_uri() +
               "\"\neload_min_resistance = { value = 0.5, unit = \"ohm\" }\n"
               "eload_max_resistance = { value = 1000, unit = \"ohm\" }\n"
               "eload_watchdog = { value = 3, unit = \"s\" }\n";
  spec.watchdog_s = 2.0;
  spec.profile_path = constant_profile(dir_, 30, 15.0);
  spec.parasitic = {{1.0, 7.5}};  // no relay combination of the bank makes 7.5 ohm: the load does
  auto run = start_hilstand_run(dir_, dir_.write("experiment.toml", experiment_toml(spec)), db_, {"--quiet"});
  macnet::ChannelReadings ch;
  ASSERT_TRUE(stand_.wait_channel([](const auto& c) { return c.stat == 2 && c.test_time_s >= 2.0; }, 15s, &ch))
      << "Stat " << ch.stat << "\n" << run->output();
  const auto before = across_ohm();
  ASSERT_TRUE(before.has_value()) << "the load is not drawing";
  ASSERT_NEAR(*before, 7.5, 0.05);
  run->signal(SIGKILL);
  const auto killed_at = Clock::now();
  std::optional<double> across = before;
  while (across && Clock::now() - killed_at < 3s) across = across_ohm();
  const double off_after_s = std::chrono::duration<double>(Clock::now() - killed_at).count();
  EXPECT_FALSE(across.has_value()) << "the load still draws, at " << *across << " ohm";
  EXPECT_LE(off_after_s, 0.5);
  RecordProperty("load_off_after_kill_s", std::to_string(off_after_s));
  ASSERT_EQ(run->wait(5s), -SIGKILL);
  const auto listed = testing::run_shell(binary("hilstand") + " runs --db " + db_);
  EXPECT_EQ(listed.status, 0) << listed.output;
  EXPECT_THAT(listed.output, HasSubstr("switched the electronic load's input off (read back)"));
}

// Whether process `pid` holds `path` open (its /proc/PID/fd links).
bool holds_open(pid_t pid, const std::string& path) {
  std::error_code ec;
  for (const auto& fd : fs::directory_iterator("/proc/" + std::to_string(pid) + "/fd", ec)) {
    if (fs::read_symlink(fd.path(), ec) == path) return true;
  }
  return false;
}

// A relay board on a serial line takes one client: the guardian is it, and the
// controller switches the relays through the line the guardian offers. Killed,
// the controller leaves the guardian to open them, as on any other board.
class GuardianSerialBoard : public ::testing::Test {
 protected:
  GuardianSerialBoard() : stand_(rig_with_watchdog(dir_, 2.0), {}, true) {}
  std::string experiment(ExperimentSpec spec) {
    spec.stand = hardware_stand(stand_.process());
    spec.watchdog_s = 2.0;
    return dir_.write("experiment.toml", experiment_toml(spec));
  }

  TempDir dir_;
  SimStand stand_;
  std::string db_ = dir_.file("results.db");
};

TEST_F(GuardianSerialBoard, TheControllerSwitchesThroughTheGuardianAndItsDeathLeavesTheRelaysOpen) {
  SimStand& stand = stand_;
  const std::string board = stand.process().addresses().relay.front();
  ASSERT_THAT(board, StartsWith("serial://"));
  const std::string board_path = board.substr(std::string("serial://").size());
  ExperimentSpec spec;
  spec.profile_path = constant_profile(dir_, 30, 15.0);
  spec.parasitic = {{1.0, 5.0}};
  auto run = start_hilstand_run(dir_, experiment(spec), db_, {"--quiet"});
  macnet::ChannelReadings ch;
  ASSERT_TRUE(stand.wait_channel([](const auto& c) { return c.stat == 2 && c.test_time_s >= 2.0; }, 15s, &ch))
      << "Stat " << ch.stat << "\n" << run->output();
  ASSERT_TRUE(stand.relay_commanded(2)) << "the controller's command did not reach the board";
  const pid_t guardian = guardian_of(*run);
  ASSERT_GT(guardian, 0) << run->output();
  EXPECT_TRUE(holds_open(guardian, board_path)) << "the guardian is not the board's client";
  EXPECT_FALSE(holds_open(run->pid(), board_path)) << "the controller opened the board's line itself";
  run->signal(SIGKILL);
  const auto killed_at = Clock::now();
  const double open_after_s = expect_relays_open_soon(stand, killed_at);
  RecordProperty("relays_open_after_kill_s", std::to_string(open_after_s));
  ASSERT_EQ(run->wait(5s), -SIGKILL);
}

}  // namespace
}  // namespace hilstand::e2e
