// The orchestration on its own: campaigns and runs in a real SQLite file,
// stands from a provider whose stands are fakes where the hardware would be.

#include "campaign/campaign.h"

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <map>
#include <stdexcept>

#include "support/temp_dir.h"
#include "store/results_reader.h"

namespace hilstand {
namespace {

using ::testing::Contains;
using ::testing::HasSubstr;

constexpr double kOpen = kOpenCircuitOhm;

// How one experiment's fake stand behaves.
struct FakeBehaviour {
  std::string open_error;     // open() throws this
  std::string connect_error;  // connect() returns this
  bool relay_stuck_closed = false;  // 10 ohm across the string, whatever the bank is told: an unsafe stop
  long stop_at_tick = -1;     // the operator asks for a stop at this tick
  std::string post_mortem;    // what the stand says after a run that did not complete
};

// Two packs at a steady 19 V, a cycler that sinks its set point, a relay bank
// and a virtual pacer, all in one.
struct FakeRig : Cycler, ParasiticLoad, Pacer {
  FakeBehaviour behaviour;
  std::atomic<bool>* stop = nullptr;
  double setpoint_a = 0;
  bool output_on = false;
  double R_p_ohm = kOpen;
  double time_s = 0;
  std::function<void(const std::string&)> note;

  StandInfo identify() override { return {"fake", 1, 3}; }
  void program_limits(const CyclerLimits&) override {
    if (note) note("found channel 1 available");
  }
  DirectStart start_direct(double current_a) override {
    output_on = true;
    setpoint_a = current_a;
    return DirectStart::kStarted;
  }
  SetPointResult set_current(double current_a) override {
    setpoint_a = current_a;
    return SetPointResult::kOk;
  }
  StandReading read() override {
    StandReading r;
    r.test_time_s = time_s;
    r.cycler_current_a = output_on ? setpoint_a : 0.0;
    r.string_voltage_v = 38.0;
    r.battery_current_a = r.cycler_current_a + (R_p_ohm == kOpen ? 0.0 : r.string_voltage_v / R_p_ohm);
    r.pack_voltage_v = {19.0, 19.0};
    return r;
  }
  void output_off() override { output_on = false; }
  bool reconnect() override { return true; }
  void connect(double resistance_ohm) override {
    if (!behaviour.relay_stuck_closed) R_p_ohm = resistance_ohm;
  }
  void open_all() override {
    if (!behaviour.relay_stuck_closed) R_p_ohm = kOpen;
  }
  std::chrono::nanoseconds wait_for_tick(long tick) override {
    time_s += 0.1;
    if (tick == behaviour.stop_at_tick) stop->store(true);
    return {};
  }
  bool real_time() const override { return false; }
};

// Records what the orchestration asked of each stand.
struct StandLog {
  std::vector<std::string> opened;  // experiment names, in order
  std::vector<std::string> closed;
};

class FakeOpenStand : public OpenStand {
 public:
  FakeOpenStand(std::string name, FakeBehaviour behaviour, std::atomic<bool>* stop, StandLog& log)
      : name_(std::move(name)), identity_("fake stand for " + name_), log_(log) {
    rig_.behaviour = std::move(behaviour);
    rig_.stop = stop;
    if (rig_.behaviour.relay_stuck_closed) rig_.R_p_ohm = 10.0;
  }
  const std::string& identity() const override { return identity_; }
  bool real_time() const override { return false; }
  std::optional<std::string> connect() override {
    if (!rig_.behaviour.connect_error.empty()) return rig_.behaviour.connect_error;
    return std::nullopt;
  }
  Cycler& cycler() override { return rig_; }
  ParasiticLoad& load() override { return rig_; }
  Pacer& pacer() override { return rig_; }
  void on_note(std::function<void(const std::string&)> note) override { rig_.note = std::move(note); }
  StandLinkCounters counters() const override { return {}; }
  std::optional<std::string> post_mortem() override {
    if (rig_.behaviour.post_mortem.empty()) return std::nullopt;
    return rig_.behaviour.post_mortem;
  }
  void close() override { log_.closed.push_back(name_); }
  FakeRig& rig() { return rig_; }

 private:
  std::string name_;
  std::string identity_;
  StandLog& log_;
  FakeRig rig_;
};

class FakeProvider : public StandProvider {
 public:
  FakeProvider(std::atomic<bool>& stop, StandLog& log) : stop_(stop), log_(log) {}
  std::map<std::string, FakeBehaviour> behaviour;  // by experiment name; the rest behave

  std::unique_ptr<OpenStand> open(const experiments::Experiment& e) override {
    log_.opened.push_back(e.name);
    const FakeBehaviour b = behaviour.count(e.name) ? behaviour.at(e.name) : FakeBehaviour{};
    if (!b.open_error.empty()) throw std::runtime_error(b.open_error);
    return std::make_unique<FakeOpenStand>(e.name, b, &stop_, log_);
  }

 private:
  std::atomic<bool>& stop_;
  StandLog& log_;
};

// Stands for runs in parallel: one clock for every stand open, as one
// simulator's is for its channels; the channel each opened on is logged.
class FakeParallelProvider : public ParallelStandProvider, private Pacer {
 public:
  FakeParallelProvider(std::atomic<bool>& stop, StandLog& log) : stop_(stop), log_(log) {}
  std::map<std::string, FakeBehaviour> behaviour;
  std::vector<std::string> channels;  // "name@channel", in the order opened
  std::size_t most_open = 0;
  std::unique_ptr<OpenStand> open(const experiments::Experiment& e) override {
    log_.opened.push_back(e.name);
    channels.push_back(fmt::format("{}@{}", e.name, e.stand.channel));
    const FakeBehaviour b = behaviour.count(e.name) ? behaviour.at(e.name) : FakeBehaviour{};
    if (!b.open_error.empty()) throw std::runtime_error(b.open_error);
    auto stand = std::make_unique<Tracked>(e.name, b, &stop_, log_, *this);
    open_.push_back(stand.get());
    most_open = std::max(most_open, open_.size());
    return stand;
  }
  Pacer& pacer() override { return *this; }
  bool real_time() const override { return false; }

 private:
  class Tracked : public FakeOpenStand {
   public:
    Tracked(std::string name, FakeBehaviour b, std::atomic<bool>* stop, StandLog& log, FakeParallelProvider& owner)
        : FakeOpenStand(std::move(name), std::move(b), stop, log), owner_(owner) {}
    ~Tracked() override { std::erase(owner_.open_, this); }
    Pacer& pacer() override { return owner_; }

   private:
    FakeParallelProvider& owner_;
  };
  std::chrono::nanoseconds wait_for_tick(long tick) override {
    for (Tracked* s : open_) s->rig().wait_for_tick(tick);
    return {};
  }
  std::atomic<bool>& stop_;
  StandLog& log_;
  std::vector<Tracked*> open_;
};

struct NoAnalysis : LiveAnalysis {
  AnalysisOutput on_sample(const SampleRow&) override { return {}; }
  AnalysisOutput finish() override { return {}; }
  std::string status_line() const override { return ""; }
};

experiments::Experiment experiment(const std::string& name) {
  experiments::Experiment e;
  e.path = "/lab/experiments/" + name + ".toml";
  e.text = "[experiment]\nname = \"" + name + "\"\n";
  e.name = name;
  e.description = "2 s at 20 A";
  e.stand.rig_path = "rigs/" + name + ".toml";
  e.battery.packs.resize(2);
  for (int k = 0; k <= 20; ++k) {
    e.profile.time_s.push_back(k / 10.0);
    e.profile.value.push_back(20.0);
  }
  e.safety.pack_min_voltage_v = 17.0;
  e.safety.pack_max_voltage_v = 21.25;
  e.safety.max_discharge_current_a = 100.0;
  e.safety.max_charge_current_a = 0.0;
  e.safety.watchdog = std::chrono::milliseconds(2000);
  return e;
}

experiments::Campaign campaign_of(const std::vector<std::string>& names) {
  experiments::Campaign c;
  c.path = "/lab/experiments/campaign.toml";
  c.text = "[campaign]\n";
  c.name = "bench";
  for (const auto& n : names) c.experiments.push_back(experiment(n));
  return c;
}

struct CampaignTest : ::testing::Test {
  hilstand::testing::TempDir dir;
  std::string db = dir.file("results.db");
  std::atomic<bool> stop{false};
  StandLog stands;
  FakeProvider provider{stop, stands};
  std::vector<std::string> log;

  CampaignResult run(const experiments::Campaign& c) {
    CampaignOptions options;
    options.make_analysis = [](const experiments::Experiment&, bool) { return std::make_unique<NoAnalysis>(); };
    options.log = [this](const std::string& line) { log.push_back(line); };
    store::ResultsStore store(db, run_store_options());
    return run_campaign(c, store, provider, options, stop);
  }
  std::vector<store::RunSummary> stored_runs() { return store::ResultsReader(db).list_runs(); }
  std::string stored_stand(std::int64_t run_id) { return store::ResultsReader(db).show_run(run_id)->stand_identity; }
  // A 2 s run at 10 Hz stores its 20 ticks and then the stop's final sample:
  // after the run's last, with the output off and every relay open.
  void expect_ticks_then_final_sample(const store::RunSummary& run) {
    EXPECT_EQ(run.sample_count, 21);
    const auto last = store::ResultsReader(db).query(
        "SELECT time_s, set_current_a, relay_closed FROM samples WHERE run_id = " + std::to_string(run.id) +
        " ORDER BY time_s DESC LIMIT 2");
    ASSERT_EQ(last.rows.size(), 2u);
    EXPECT_NEAR(std::get<double>(last.rows[1][0]), 2.0, 1e-9);  // the run's last tick
    EXPECT_GT(std::get<double>(last.rows[0][0]), 2.0);
    EXPECT_EQ(std::get<double>(last.rows[0][1]), 0.0);
    EXPECT_EQ(std::get<std::int64_t>(last.rows[0][2]), 0);
  }
};

TEST_F(CampaignTest, RunsEveryExperimentInOrderIntoOneCampaign) {
  const CampaignResult r = run(campaign_of({"a", "b"}));
  EXPECT_FALSE(r.stopped);
  EXPECT_GT(r.campaign_id, 0);
  ASSERT_EQ(r.runs.size(), 2u);
  EXPECT_EQ(r.runs[0].result.outcome, RunOutcome::kCompleted);
  EXPECT_EQ(r.runs[1].result.outcome, RunOutcome::kCompleted);
  EXPECT_EQ(stands.opened, (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(stands.closed, (std::vector<std::string>{"a", "b"}));

  const auto runs = stored_runs();
  ASSERT_EQ(runs.size(), 2u);
  for (std::size_t i = 0; i < runs.size(); ++i) {
    EXPECT_EQ(runs[i].id, r.runs[i].run_id);
    EXPECT_EQ(runs[i].outcome, RunOutcome::kCompleted);
    EXPECT_EQ(runs[i].campaign_id, r.campaign_id);
    EXPECT_EQ(runs[i].campaign_position, static_cast<std::int64_t>(i));
    expect_ticks_then_final_sample(runs[i]);
  }
  EXPECT_EQ(stored_stand(r.runs[1].run_id), "fake stand for b");
  EXPECT_THAT(log, Contains(fmt::format("run {} (a): 2 s at 20 A on fake stand for a", r.runs[0].run_id)));
  // The stand's notes reach the log and the run's events.
  EXPECT_THAT(log, Contains("a: found channel 1 available"));
  EXPECT_GE(store::ResultsReader(db).show_run(r.runs[0].run_id)->event_count, 1);
}

TEST_F(CampaignTest, AStandThatDoesNotOpenGetsAFailedRunRowWithTheReason) {
  provider.behaviour["a"].open_error = "bench 3 has no rig";
  const CampaignResult r = run(campaign_of({"a", "b"}));
  ASSERT_EQ(r.runs.size(), 2u);
  EXPECT_EQ(r.runs[0].result.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.runs[0].result.end_kind, EndKind::kStandUnavailable);
  EXPECT_EQ(r.runs[0].result.reason, "stand not available: bench 3 has no rig");
  EXPECT_EQ(r.runs[1].result.outcome, RunOutcome::kCompleted);  // the next stand is tried
  EXPECT_EQ(stands.closed, (std::vector<std::string>{"b"}));

  const auto runs = stored_runs();
  ASSERT_EQ(runs.size(), 2u);
  EXPECT_EQ(runs[0].outcome, RunOutcome::kFailed);
  EXPECT_EQ(runs[0].reason, "stand not available: bench 3 has no rig");
  EXPECT_EQ(store::ResultsReader(db).run(runs[0].id).end_kind, EndKind::kStandUnavailable);  // stored as the kind
  EXPECT_EQ(runs[0].sample_count, 0);
  EXPECT_EQ(stored_stand(runs[0].id), "rigs/a.toml");  // the stand as the experiment names it
  EXPECT_THAT(log, Contains("a: failed: stand not available: bench 3 has no rig"));
}

TEST_F(CampaignTest, AStandThatDoesNotConnectFailsItsRunAndIsClosed) {
  provider.behaviour["a"].connect_error = "relay bank tcp://127.0.0.1:9: connection refused";
  provider.behaviour["a"].post_mortem = "hilstand-sim had exited (status 1)";
  const CampaignResult r = run(campaign_of({"a"}));
  ASSERT_EQ(r.runs.size(), 1u);
  EXPECT_EQ(r.runs[0].result.outcome, RunOutcome::kFailed);
  const std::string reason =
      "relay bank tcp://127.0.0.1:9: connection refused; hilstand-sim had exited (status 1)";
  EXPECT_EQ(r.runs[0].result.reason, reason);
  EXPECT_EQ(stands.closed, (std::vector<std::string>{"a"}));
  const auto runs = stored_runs();
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_EQ(runs[0].outcome, RunOutcome::kFailed);
  EXPECT_EQ(runs[0].reason, reason);
  EXPECT_EQ(runs[0].sample_count, 0);  // nothing was energised
  EXPECT_THAT(log, Contains(fmt::format("run {} (a): failed: {}", runs[0].id, reason)));
}

TEST_F(CampaignTest, AnAnalysisThatDoesNotBuildFailsTheRunNamingIt) {
  CampaignOptions options;
  options.make_analysis = [](const experiments::Experiment&, bool) -> std::unique_ptr<LiveAnalysis> {
    throw std::runtime_error("flight plan plans/x.toml: no such file");
  };
  {
    store::ResultsStore store(db, run_store_options());
    const CampaignResult r = run_campaign(campaign_of({"a"}), store, provider, options, stop);
    ASSERT_EQ(r.runs.size(), 1u);
    EXPECT_EQ(r.runs[0].result.reason, "a could not run: flight plan plans/x.toml: no such file");
  }
  EXPECT_EQ(stored_runs().at(0).outcome, RunOutcome::kFailed);
  EXPECT_EQ(stands.closed, (std::vector<std::string>{"a"}));
}

TEST_F(CampaignTest, AnUnsafeStopSkipsTheRestOfTheCampaign) {
  provider.behaviour["a"].relay_stuck_closed = true;
  const CampaignResult r = run(campaign_of({"a", "b", "c"}));
  EXPECT_TRUE(r.stopped);
  ASSERT_EQ(r.runs.size(), 1u);
  EXPECT_EQ(r.runs[0].result.outcome, RunOutcome::kUnsafeStop);
  EXPECT_THAT(r.runs[0].result.reason, HasSubstr("UNSAFE STOP"));
  // The stand left unsafe is not energised again: the others were never opened.
  EXPECT_EQ(stands.opened, (std::vector<std::string>{"a"}));
  const auto runs = stored_runs();
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_EQ(runs[0].outcome, RunOutcome::kUnsafeStop);
  EXPECT_THAT(log, Contains("b not run: an earlier run's stop could not make the stand safe"));
  EXPECT_THAT(log, Contains("c not run: an earlier run's stop could not make the stand safe"));
}

TEST_F(CampaignTest, AnOperatorStopAbortsTheRunAndSkipsTheRest) {
  provider.behaviour["a"].stop_at_tick = 5;
  const CampaignResult r = run(campaign_of({"a", "b"}));
  EXPECT_TRUE(r.stopped);
  ASSERT_EQ(r.runs.size(), 1u);
  EXPECT_EQ(r.runs[0].result.outcome, RunOutcome::kAborted);
  EXPECT_EQ(stands.opened, (std::vector<std::string>{"a"}));
  EXPECT_EQ(stands.closed, (std::vector<std::string>{"a"}));
  const auto runs = stored_runs();
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_EQ(runs[0].outcome, RunOutcome::kAborted);
  EXPECT_THAT(log, Contains("stopped: b not run"));
}

TEST_F(CampaignTest, ASingleExperimentMakesNoCampaignRow) {
  experiments::Campaign c = campaign_of({"a"});
  c.single_experiment = true;
  const CampaignResult r = run(c);
  EXPECT_EQ(r.campaign_id, 0);
  const auto runs = stored_runs();
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_FALSE(runs[0].campaign_id.has_value());
  EXPECT_EQ(runs[0].outcome, RunOutcome::kCompleted);
}

TEST(LatenessSummary, GivesMedianPercentileAndWorst) {
  EXPECT_EQ(lateness_summary({}), "no real-time ticks");
  EXPECT_EQ(lateness_summary({3.0, 1.0, 2.0}),
            "tick lateness over 3 ticks: median 2.000 ms, 99th percentile 3.000 ms, worst 3.000 ms");
}

}  // namespace
}  // namespace hilstand

namespace hilstand {
namespace {

struct ParallelCampaignTest : CampaignTest {
  FakeParallelProvider parallel{stop, stands};
  CampaignResult run_parallel(experiments::Campaign c) {
    c.parallel = true;
    CampaignOptions options;
    options.make_analysis = [](const experiments::Experiment&, bool) { return std::make_unique<NoAnalysis>(); };
    options.log = [this](const std::string& line) { log.push_back(line); };
    store::WriterOptions wo;
    wo.store = run_store_options();
    store::StoreWriter writer(db, wo);
    return run_campaign_parallel(c, writer, parallel, options, stop);
  }
};

TEST_F(ParallelCampaignTest, EveryExperimentRunsAtOnceIntoItsOwnRowThroughOneWriter) {
  experiments::Campaign c = campaign_of({"a", "b", "c"});
  for (int k = 0; k < 3; ++k) c.experiments[static_cast<std::size_t>(k)].stand.channel = k + 1;
  const CampaignResult r = run_parallel(c);
  EXPECT_FALSE(r.stopped);
  ASSERT_EQ(r.runs.size(), 3u);
  for (const auto& run : r.runs) EXPECT_EQ(run.result.outcome, RunOutcome::kCompleted) << run.result.reason;
  EXPECT_EQ(r.orchestrator.most_runs, 3u);
  EXPECT_EQ(parallel.most_open, 3u);
  EXPECT_LT(r.orchestrator.ticks, 40);  // one clock: 2 s and the stop check, not three times that
  EXPECT_EQ(stands.closed.size(), 3u);
  const auto runs = stored_runs();
  ASSERT_EQ(runs.size(), 3u);
  for (std::size_t i = 0; i < runs.size(); ++i) {
    EXPECT_EQ(runs[i].outcome, RunOutcome::kCompleted);
    expect_ticks_then_final_sample(runs[i]);
    EXPECT_EQ(runs[i].campaign_position, static_cast<std::int64_t>(i));
  }
}

TEST_F(ParallelCampaignTest, AStandThatFailsFailsItsRunAloneAndTheOthersComplete) {
  parallel.behaviour["a"].open_error = "bench 3 has no rig";
  parallel.behaviour["b"].connect_error = "relay bank: connection refused";
  parallel.behaviour["c"].stop_at_tick = 1000;  // never
  const CampaignResult r = run_parallel(campaign_of({"a", "b", "c"}));
  ASSERT_EQ(r.runs.size(), 3u);
  const auto runs = stored_runs();
  ASSERT_EQ(runs.size(), 3u);
  EXPECT_EQ(runs[0].outcome, RunOutcome::kFailed);
  EXPECT_EQ(runs[0].reason, "stand not available: bench 3 has no rig");
  EXPECT_EQ(runs[1].outcome, RunOutcome::kFailed);
  EXPECT_EQ(runs[1].reason, "relay bank: connection refused");
  EXPECT_EQ(runs[2].outcome, RunOutcome::kCompleted);
  expect_ticks_then_final_sample(runs[2]);
}

TEST_F(ParallelCampaignTest, ExperimentsWaitForAChannelAndTakeItWhenItFrees) {
  experiments::Campaign c = campaign_of({"a", "b", "c"});
  c.channels = {7, 3};
  const CampaignResult r = run_parallel(c);
  ASSERT_EQ(r.runs.size(), 3u);
  for (const auto& run : r.runs) EXPECT_EQ(run.result.outcome, RunOutcome::kCompleted) << run.result.reason;
  EXPECT_EQ(r.orchestrator.most_runs, 2u);
  // a and b start on 7 and 3; c on the first freed (a's, who ended first: both equally long, a started first).
  ASSERT_EQ(parallel.channels.size(), 3u);
  EXPECT_EQ(parallel.channels[0], "a@7");
  EXPECT_EQ(parallel.channels[1], "b@3");
  EXPECT_EQ(parallel.channels[2], "c@7");
  EXPECT_EQ(r.runs[2].channel, 7);
}

TEST_F(ParallelCampaignTest, AnUnsafeStopStartsNothingMoreAndTheRunsUnderWayFinish) {
  experiments::Campaign c = campaign_of({"a", "b", "c"});
  c.channels = {1, 2};
  parallel.behaviour["a"].relay_stuck_closed = true;
  const CampaignResult r = run_parallel(c);
  EXPECT_TRUE(r.stopped);
  ASSERT_EQ(r.runs.size(), 2u);
  EXPECT_EQ(r.runs[0].result.outcome, RunOutcome::kUnsafeStop);
  EXPECT_EQ(r.runs[1].result.outcome, RunOutcome::kCompleted);
  EXPECT_EQ(stands.opened, (std::vector<std::string>{"a", "b"}));  // c never opened
  EXPECT_THAT(log, Contains("c not run: an earlier run's stop could not make its stand safe"));
}

TEST_F(ParallelCampaignTest, AnOperatorStopAbortsEveryRunAndStartsNoMore) {
  experiments::Campaign c = campaign_of({"a", "b", "c"});
  c.channels = {1, 2};
  parallel.behaviour["a"].stop_at_tick = 5;
  const CampaignResult r = run_parallel(c);
  EXPECT_TRUE(r.stopped);
  ASSERT_EQ(r.runs.size(), 2u);
  for (const auto& run : r.runs) EXPECT_EQ(run.result.outcome, RunOutcome::kAborted);
  EXPECT_THAT(log, Contains("stopped: c not run"));
}

}  // namespace
}  // namespace hilstand
