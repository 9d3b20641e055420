// Runs in parallel: a campaign's experiments at once on the
// channels of one simulated stand, through one `hilstand run` process. What
// they record must be what running them one by one records (the same seeds,
// the same channels), and one run's end must not disturb the others.

#include <fmt/format.h>
#include <gmock/gmock.h>

#include <algorithm>
#include <regex>
#include <thread>

#include "e2e_fixture.h"

namespace hilstand::e2e {
namespace {

using ::testing::HasSubstr;

const std::string kFourChannelRig = source("profiles/rigs/edge540-4ch.toml");

// Rows of a table, every column, in a fixed order.
std::vector<std::vector<store::Value>> rows(const std::string& db, const std::string& sql) {
  return store::ResultsReader(db).query(sql).rows;
}

// Every row of a run until its stop, identical; the stop's own rows (the final
// sample after output off and relays open, its estimates and the "safe" event)
// identical in number and in what was commanded. Their readings are not
// compared: the relay-open command travels on the relay board's link, and in
// virtual time nothing orders it against the cycler's clock, so the resistor's
// last milliseconds across the pack (a few mV at the final sample) differ from
// one replay to the next.
void expect_same_rows(const std::string& a, const std::string& b) {
  const std::vector<std::pair<std::string, std::string>> tables = {
      {"samples", "run_id, time_s"},
      {"estimates", "run_id, time_s, pack"},
      {"predictions", "run_id, time_s, pack"},
      {"parasitic_estimates", "run_id, time_s"},
      {"events", "run_id, time_s, kind, detail"}};
  for (const auto& [table, order] : tables) {
    const std::string before_stop = fmt::format(
        "SELECT * FROM {0} t WHERE t.time_s < (SELECT max(s.time_s) FROM samples s WHERE s.run_id = t.run_id) "
        "ORDER BY {1}",
        table, order);
    const auto ra = rows(a, before_stop);
    const auto rb = rows(b, before_stop);
    EXPECT_FALSE(ra.empty()) << table;
    ASSERT_EQ(ra.size(), rb.size()) << table;
    std::size_t differ = 0;
    for (std::size_t i = 0; i < ra.size(); ++i) differ += ra[i] != rb[i];
    EXPECT_EQ(differ, 0u) << table << ": rows that differ";
    const std::string count = fmt::format("SELECT run_id, count(*) FROM {} GROUP BY run_id ORDER BY run_id", table);
    EXPECT_EQ(rows(a, count), rows(b, count)) << table << ": rows per run";
  }
  const std::string final_samples =
      "SELECT run_id, time_s, set_current_a, relay_closed FROM samples s WHERE s.time_s = "
      "(SELECT max(time_s) FROM samples m WHERE m.run_id = s.run_id) ORDER BY run_id";
  EXPECT_EQ(rows(a, final_samples), rows(b, final_samples)) << "the stop's final samples";
}

class Parallel : public ::testing::Test {
 protected:
  // Four experiments (no load, 10, 5 and 1 ohm at 20 s) on the first
  // `duration_s` of the flight, each its own seed, on the four-channel rig.
  std::vector<std::string> experiments(double duration_s, const std::string& extra_for_last = "") {
    const std::string flight = first_seconds_of_flight(dir_, duration_s);
    std::vector<std::string> files;
    const std::vector<double> loads = {0, 10, 5, 1};
    for (std::size_t k = 0; k < loads.size(); ++k) {
      ExperimentSpec spec;
      spec.name = loads[k] == 0 ? "nominal" : fmt::format("rp{:g}", loads[k]);
      spec.stand = fmt::format("rig = \"{}\"\nchannel = 1\n", kFourChannelRig);
      spec.profile_path = flight;
      if (loads[k] > 0) spec.parasitic.push_back({20, loads[k]});
      spec.watchdog_s = 2.0;
      std::string text = experiment_toml(spec);
      text = std::regex_replace(text, std::regex("seed = 11"), fmt::format("seed = {}", k + 1));
      if (k + 1 == loads.size()) text = std::regex_replace(text, std::regex("\\[safety\\]"), extra_for_last + "[safety]");
      files.push_back(dir_.write(spec.name + ".toml", text));
    }
    return files;
  }
  std::string campaign(const std::string& name, const std::vector<std::string>& files, bool parallel,
                       const std::string& extra = "channels = [1, 2, 3, 4]\n") {
    std::string list;
    for (const auto& f : files) list += fmt::format("{}\"{}\"", list.empty() ? "" : ", ", f);
    return dir_.write(name + ".toml", fmt::format("[campaign]\nname = \"{}\"\nexperiments = [{}]\nparallel = {}\n{}",
                                                  name, list, parallel ? "true" : "false", extra));
  }
  int run(const std::string& file, const std::string& db, std::vector<std::string> extra = {},
          std::chrono::milliseconds timeout = 300s) {
    auto child = start_hilstand_run(dir_, file, db, std::move(extra), {}, fs::path(db).stem().string() + ".log");
    const int status = child->wait(timeout);
    last_output_ = child->output();
    return status;
  }

  TempDir dir_;
  std::string last_output_;
};

TEST_F(Parallel, FourRunsAtOnceRecordWhatTheyRecordOneByOne) {
  const auto files = experiments(60);
  const std::string par = dir_.file("parallel.db"), seq = dir_.file("one-by-one.db");
  ASSERT_EQ(run(campaign("at-once", files, true), par), 0) << last_output_;
  EXPECT_THAT(last_output_, HasSubstr("4 run(s) in parallel, at most 4 at once"));
  ASSERT_EQ(run(campaign("one-by-one", files, false), seq), 0) << last_output_;
  const auto runs_par = runs(par), runs_seq = runs(seq);
  ASSERT_EQ(runs_par.size(), 4u);
  ASSERT_EQ(runs_seq.size(), 4u);
  for (const auto& r : runs_par) EXPECT_EQ(r.outcome, RunOutcome::kCompleted) << r.name << ": " << r.reason;
  expect_same_rows(par, seq);
  // Each on its own channel, as its channel column says.
  const auto channels =
      store::ResultsReader(par).query("SELECT channel FROM runs ORDER BY id");
  ASSERT_EQ(channels.rows.size(), 4u);
  for (std::size_t k = 0; k < 4; ++k) EXPECT_EQ(std::get<std::int64_t>(channels.rows[k][0]), static_cast<std::int64_t>(k + 1));
}

TEST_F(Parallel, ARunAtItsLimitsEndsAloneAndTheOthersComplete) {
  // The 1 ohm run may draw at most 30 A: its load takes it over at 20 s.
  const auto files = experiments(40, "");
  std::string text = read_text(files.back());
  text = std::regex_replace(text, std::regex("max_discharge_current = \\{ value = 100"),
                            "max_discharge_current = { value = 30");
  dir_.write("rp1.toml", text);
  const std::string db = dir_.file("limits.db");
  EXPECT_EQ(run(campaign("limits", files, true), db), 4) << last_output_;  // a run failed
  for (const auto& r : runs(db)) {
    if (r.name == "rp1") {
      EXPECT_EQ(r.outcome, RunOutcome::kFailed);
      EXPECT_THAT(r.reason, HasSubstr("above the 30.0 A limit"));
      // Ended within a second of its load going on at 20 s; then the stop's
      // readings, 0.9 s, the last of them the final sample.
      EXPECT_LT(r.duration_s.value_or(99), 21.0 + 0.9);
    } else {
      EXPECT_EQ(r.outcome, RunOutcome::kCompleted) << r.name << ": " << r.reason;
      EXPECT_NEAR(r.duration_s.value_or(0), 40.9, 0.2) << r.name;  // the profile, then the stop's final sample
    }
  }
}

TEST_F(Parallel, OneExperimentOnSeveralChannelsAtOnce) {
  const auto files = experiments(30);
  const std::string db = dir_.file("channels.db");
  ASSERT_EQ(run(files[1], db, {"--channels", "2-4"}), 0) << last_output_;
  const auto r = store::ResultsReader(db).query(
      "SELECT experiment_name, channel, outcome FROM runs ORDER BY id");
  ASSERT_EQ(r.rows.size(), 3u);
  for (std::size_t k = 0; k < 3; ++k) {
    EXPECT_EQ(std::get<std::string>(r.rows[k][0]), "rp10");
    EXPECT_EQ(std::get<std::int64_t>(r.rows[k][1]), static_cast<std::int64_t>(k + 2));
    EXPECT_EQ(std::get<std::string>(r.rows[k][2]), "completed");
  }
  // Each channel its own noise: the same experiment reads differently on each.
  EXPECT_GT(scalar_double(db, "SELECT COUNT(DISTINCT pack1_voltage_v) FROM samples WHERE time_s = 10.0"), 1.0);
}

TEST_F(Parallel, MoreExperimentsThanChannelsWaitForOneToFree) {
  const auto files = experiments(30);
  const std::string db = dir_.file("queue.db");
  ASSERT_EQ(run(campaign("queue", files, true, "channels = [3, 4]\n"), db), 0) << last_output_;
  const auto r = store::ResultsReader(db).query(
      "SELECT experiment_name, channel, outcome FROM runs ORDER BY id");
  ASSERT_EQ(r.rows.size(), 4u);
  std::vector<std::int64_t> used;
  for (const auto& row : r.rows) {
    EXPECT_EQ(std::get<std::string>(row[2]), "completed");
    used.push_back(std::get<std::int64_t>(row[1]));
  }
  EXPECT_THAT(used, ::testing::Each(::testing::AnyOf(3, 4)));
  EXPECT_THAT(last_output_, HasSubstr("at most 2 at once"));
}

TEST_F(Parallel, RunsOnTwoSimulatedStandsAtOnceShareOneClock) {
  const auto files = experiments(30);
  // Two on the four-channel rig, two on the two-channel paper stand: two simulators.
  std::vector<std::string> mixed;
  for (std::size_t k = 0; k < files.size(); ++k) {
    std::string text = read_text(files[k]);
    if (k >= 2) text = std::regex_replace(text, std::regex("edge540-4ch\\.toml"), "edge540-stand.toml");
    text = std::regex_replace(text, std::regex("channel = 1"), fmt::format("channel = {}", k % 2 + 1));
    mixed.push_back(dir_.write(fmt::format("mixed{}.toml", k), text));
  }
  const std::string db = dir_.file("two-stands.db");
  ASSERT_EQ(run(campaign("two-stands", mixed, true, ""), db), 0) << last_output_;
  EXPECT_THAT(last_output_, HasSubstr("at most 4 at once"));
  const auto r = store::ResultsReader(db).query("SELECT stand_identity, outcome FROM runs ORDER BY id");
  ASSERT_EQ(r.rows.size(), 4u);
  for (std::size_t k = 0; k < 4; ++k) {
    EXPECT_THAT(std::get<std::string>(r.rows[k][0]), HasSubstr(k < 2 ? "edge540-4ch.toml" : "edge540-stand.toml"));
    EXPECT_EQ(std::get<std::string>(r.rows[k][1]), "completed");
  }
  EXPECT_EQ(scalar_double(db, "SELECT COUNT(*) FROM samples"), 4 * 301.0);  // each: 300, and the final sample
}

TEST_F(Parallel, TwoExperimentsOnOneChannelAreRefusedBeforeAnythingRuns) {
  const auto files = experiments(30);
  const std::string db = dir_.file("refused.db");
  EXPECT_EQ(run(campaign("same-channel", files, true, ""), db), 2);
  EXPECT_THAT(last_output_, HasSubstr("both run on channel 1"));
  EXPECT_FALSE(fs::exists(db));
  EXPECT_EQ(run(files[0], db, {"--channels", "2-x"}), 2);
  EXPECT_THAT(last_output_, HasSubstr("--channels '2-x'"));
  EXPECT_EQ(run(files[0], db, {"--channels", "9"}), 2);  // the rig has four
  EXPECT_THAT(last_output_, HasSubstr("channel 9"));
  EXPECT_FALSE(fs::exists(db));
}

// Four runs on the simulator the test started (real time), each on its own
// channel and relays, a 10 ohm load from 1 s: the campaign file.
std::string four_channel_campaign(const TempDir& dir, const SimStand& stand, const std::string& name) {
  const std::string flight = first_seconds_of_flight(dir, 120);
  std::string list;
  for (int ch = 1; ch <= 4; ++ch) {
    ExperimentSpec spec;
    spec.name = fmt::format("ch{}", ch);
    spec.stand = fmt::format("cycler = \"{}\"\nrelays = \"{}\"\nchannel = {}\n", stand.cycler_uri(),
                             stand.process().addresses().relay.front(), ch);
    for (int k = 0; k < 3; ++k) {
      spec.stand += fmt::format("[[stand.relay]]\nrelay = {}\nresistance = {{ value = {}, unit = \"ohm\" }}\n",
                                3 * (ch - 1) + k + 1, std::vector<int>{10, 5, 1}[static_cast<std::size_t>(k)]);
    }
    spec.profile_path = flight;
    spec.parasitic.push_back({1.0, 10});
    spec.watchdog_s = 2.0;
    list += fmt::format("{}\"{}\"", list.empty() ? "" : ", ", dir.write(spec.name + ".toml", experiment_toml(spec)));
  }
  return dir.write(name + ".toml", fmt::format("[campaign]\nname = \"{}\"\nexperiments = [{}]\nparallel = true\n",
                                               name, list));
}

// Waits until every channel's resistor is connected: every run under way.
bool all_under_way(SimStand& stand) {
  const auto deadline = Clock::now() + 30s;
  while (Clock::now() < deadline && stand.relays_not_open().size() < 4) std::this_thread::sleep_for(50ms);
  return stand.relays_not_open().size() == 4;
}

// Ctrl-C stops every run, and each stand is left safe: on the simulator the
// test started, every channel's output off and every relay open.
TEST_F(Parallel, CtrlCStopsEveryRunSafely) {
  SimStand stand(kFourChannelRig);
  const std::string db = dir_.file("ctrl-c.db");
  auto child = start_hilstand_run(dir_, four_channel_campaign(dir_, stand, "ctrl-c"), db);
  ASSERT_TRUE(all_under_way(stand)) << child->output();
  // While they run: one line each, by channel, from the database being
  // written, once every run has a committed second of samples and its relay's.
  const std::string listing = dir_.file("active.json");
  macnet::Json active;
  auto all_listed = [&] {
    if (std::system(fmt::format("{} runs --active --format json --db {} > {}", binary("hilstand"), db, listing).c_str()) !=
        0) {
      return false;
    }
    active = macnet::Json::parse(read_text(listing), nullptr, false);
    if (!active.is_array() || active.size() != 4) return false;
    for (const auto& a : active) {
      if (!(a["run_time_s"].is_number() && a["run_time_s"].get<double>() > 1.0 && a["relay_ohm"] == 10.0)) return false;
    }
    return true;
  };
  for (const auto deadline = Clock::now() + 15s; !all_listed() && Clock::now() < deadline;) {
    std::this_thread::sleep_for(100ms);
  }
  ASSERT_EQ(active.size(), 4u) << active.dump();
  for (std::size_t k = 0; k < 4; ++k) {
    EXPECT_EQ(active[k]["channel"], static_cast<int>(k + 1));
    EXPECT_EQ(active[k]["name"], fmt::format("ch{}", k + 1));
    EXPECT_GT(active[k]["run_time_s"].get<double>(), 1.0);
    EXPECT_EQ(active[k]["relay_ohm"], 10.0);
    EXPECT_GT(active[k]["pack1_v"].get<double>(), 19.0);
  }
  child->signal(SIGINT);
  EXPECT_EQ(child->wait(30s), 3) << child->output();
  EXPECT_TRUE(stand.relays_not_open().empty());
  const auto st = stand.state();
  for (const auto& ch : st["Channels"]) EXPECT_EQ(ch["LoadCurrent_A"].get<double>(), 0.0);
  const auto all = runs(db);
  ASSERT_EQ(all.size(), 4u);
  for (const auto& r : all) {
    EXPECT_EQ(r.outcome, RunOutcome::kAborted) << r.name << ": " << r.reason;
    const auto kinds = event_kinds(db, r.id);
    EXPECT_TRUE(std::find(kinds.begin(), kinds.end(), "relay_switch") != kinds.end()) << r.name;
  }
  EXPECT_EQ(scalar_double(db, "SELECT COUNT(*) FROM events WHERE detail LIKE 'stop verified%'"), 4.0);
}

// `hilstand stop RUN`: a signal to the controller for that run alone. Its
// stand is made safe; the other three go on.
TEST_F(Parallel, OneRunIsStoppedAloneByASignalForIt) {
  SimStand stand(kFourChannelRig);
  const std::string db = dir_.file("stop-one.db");
  auto child = start_hilstand_run(dir_, four_channel_campaign(dir_, stand, "stop-one"), db);
  ASSERT_TRUE(all_under_way(stand)) << child->output();
  const std::string out = dir_.file("stop.out");
  ASSERT_EQ(std::system(fmt::format("{} stop 2 --db {} > {} 2>&1", binary("hilstand"), db, out).c_str()), 0)
      << read_text(out);
  EXPECT_THAT(read_text(out), HasSubstr("to stop run 2"));
  // Run 2 (channel 2) ends; its relays (4-6) open; the others keep theirs closed.
  const auto deadline = Clock::now() + 10s;
  RunOutcome outcome = RunOutcome::kRunning;
  while (Clock::now() < deadline && outcome == RunOutcome::kRunning) {
    for (const auto& r : runs(db)) {
      if (r.id == 2) outcome = r.outcome;
    }
    std::this_thread::sleep_for(50ms);
  }
  EXPECT_EQ(outcome, RunOutcome::kAborted) << child->output();
  EXPECT_EQ(store::ResultsReader(db).run(2).end_kind, EndKind::kOperatorStop);
  EXPECT_EQ(stand.relays_not_open(), (std::vector<int>{1, 7, 10}));
  EXPECT_EQ(stand.state()["Channels"][1]["LoadCurrent_A"].get<double>(), 0.0);
  for (const auto& r : runs(db)) {
    if (r.id != 2) {
      EXPECT_EQ(r.outcome, RunOutcome::kRunning) << r.name;
    }
  }
  // A stop for a run that is not running is refused, and changes nothing.
  EXPECT_NE(std::system(fmt::format("{} stop 2 --db {} > {} 2>&1", binary("hilstand"), db, out).c_str()), 0);
  EXPECT_THAT(read_text(out), HasSubstr("run 2 is not running (aborted)"));
  child->signal(SIGINT);
  EXPECT_EQ(child->wait(30s), 3) << child->output();
  EXPECT_THAT(child->output(), HasSubstr("stop requested for run 2"));
  const auto all = runs(db);
  ASSERT_EQ(all.size(), 4u);
  EXPECT_THAT(all[1].reason, HasSubstr("operator stop"));
  EXPECT_TRUE(stand.relays_not_open().empty());
}

// The controller of four parallel runs killed, a resistor across each string:
// each run's guardian opens its own relays within 0.5 s, and each says so
// where `hilstand runs` shows it.
TEST_F(Parallel, ControllerKilledEachRunsGuardianOpensItsRelays) {
  SimStand stand(kFourChannelRig);
  const std::string db = dir_.file("killed.db");
  auto child = start_hilstand_run(dir_, four_channel_campaign(dir_, stand, "killed"), db);
  ASSERT_TRUE(all_under_way(stand)) << child->output();
  child->signal(SIGKILL);
  const auto killed_at = Clock::now();
  std::vector<int> closed = stand.relays_not_open();
  while (!closed.empty() && Clock::now() - killed_at < 3s) closed = stand.relays_not_open();
  const double open_after_s = std::chrono::duration<double>(Clock::now() - killed_at).count();
  EXPECT_THAT(closed, ::testing::IsEmpty());
  EXPECT_LE(open_after_s, 0.5);
  RecordProperty("relays_open_after_kill_s", std::to_string(open_after_s));
  ASSERT_EQ(child->wait(5s), -SIGKILL);
  const std::string out = dir_.file("runs.out");
  // The guardians write their records as they act: wait for the four.
  std::string listed;
  for (const auto deadline = Clock::now() + 5s; Clock::now() < deadline; std::this_thread::sleep_for(50ms)) {
    ASSERT_EQ(std::system(fmt::format("{} runs --db {} > {} 2>&1", binary("hilstand"), db, out).c_str()), 0);
    listed = read_text(out);
    std::size_t n = 0;
    for (auto at = listed.find("guardian: run "); at != std::string::npos; at = listed.find("guardian: run ", at + 1)) ++n;
    if (n == 4) break;
  }
  for (int ch = 1; ch <= 4; ++ch) {
    EXPECT_THAT(listed, HasSubstr(fmt::format("on cycler {} channel {}", stand.cycler_uri(), ch))) << listed;
    EXPECT_THAT(listed, HasSubstr(fmt::format("commanded relays {},{},{} open", 3 * ch - 2, 3 * ch - 1, 3 * ch)));
  }
}

// The shipped campaign, whole: under 5 s here in virtual time (quoted in the
// issue's closing note), and the same rows as one by one.
TEST(ParallelCampaign, TheShippedCampaignRecordsWhatItRecordsOneByOne) {
  TempDir dir;
  const std::string par = dir.file("parallel.db"), seq = dir.file("one-by-one.db");
  auto a = start_hilstand_run(dir, source("experiments/paper-campaign-parallel.toml"), par, {"--quiet"}, {}, "a.log");
  ASSERT_EQ(a->wait(300s), 0) << a->output();
  std::string text = read_text(source("experiments/paper-campaign-parallel.toml"));
  text = std::regex_replace(text, std::regex("parallel = true"), "parallel = false");
  text = std::regex_replace(text, std::regex("\"paper-"), fmt::format("\"{}", source("experiments/paper-")));
  text = std::regex_replace(text, std::regex("\"\\.\\./profiles/"), fmt::format("\"{}", source("profiles/")));
  auto b = start_hilstand_run(dir, dir.write("one-by-one.toml", text), seq, {"--quiet"}, {}, "b.log");
  ASSERT_EQ(b->wait(300s), 0) << b->output();
  expect_same_rows(par, seq);
}

}  // namespace
}  // namespace hilstand::e2e
