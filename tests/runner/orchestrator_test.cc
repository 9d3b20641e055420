#include "runner/orchestrator.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <functional>
#include <memory>

#include "runner/fake_stand.h"
#include "records/records.h"

namespace hilstand {
namespace {

using namespace fakes;
using ::testing::HasSubstr;

// One clock for every fake stand, as hilstand-sim's is for its channels; a
// hook runs at a given tick (to stop a run from outside, as a signal would).
struct SharedPacer : Pacer {
  std::vector<FakeStand*> stands;
  long ticks = 0;
  std::function<void(long)> at_tick;
  std::chrono::nanoseconds wait_for_tick(long tick) override {
    ticks = tick;
    for (FakeStand* s : stands) s->advance(0.1);
    if (at_tick) at_tick(tick);
    return {};
  }
  bool real_time() const override { return false; }
};

// A cycler link shared by several fake channels: it carries their calls in
// one batch (as one pipelined round trip would), and records how many.
struct FakeLink : TickLink {
  int batches = 0;
  std::vector<std::size_t> batch_sizes;
  bool fail = false;  // the link is gone: every call on it fails
  void carry(const std::vector<TickCall*>& calls) override {
    ++batches;
    batch_sizes.push_back(calls.size());
    if (fail) throw DeviceError("cycler link", "connection reset", true);
    for (TickCall* c : calls) carry_directly(*c);
  }
};

struct LinkedStand : FakeStand {
  TickLink* link = nullptr;
  TickLink* tick_link() override { return link; }
};

// A channel of the bench: its stand, analysis and recorder.
struct Channel {
  LinkedStand stand;
  NoAnalysis analysis;
  MemoryRecorder recorder;
};

struct OrchestratorTest : ::testing::Test {
  std::vector<std::unique_ptr<Channel>> channels;
  SharedPacer pacer;
  std::atomic<bool> stop_all{false};

  Channel& channel(std::size_t k) {
    while (channels.size() <= k) {
      channels.push_back(std::make_unique<Channel>());
      pacer.stands.push_back(&channels.back()->stand);
    }
    return *channels[k];
  }
  OrchestratedRun run_on(std::size_t k, RunPlan plan) {
    Channel& c = channel(k);
    OrchestratedRun r;
    r.name = fmt::format("run {}", k);
    r.cycler = &c.stand;
    r.load = &c.stand;
    r.analysis = &c.analysis;
    r.recorder = &c.recorder;
    r.plan = std::move(plan);
    return r;
  }
};

RunPlan parasitic_plan(double current_a, double duration_s, double at_s, double ohm) {
  RunPlan plan = constant_plan(current_a, duration_s);
  plan.parasitic.push_back({at_s, ohm, std::nullopt});
  return plan;
}

// What one run alone records, on a fresh stand of its own.
std::vector<SampleRow> alone(const RunPlan& plan) {
  FakeStand stand;
  VirtualPacer pacer(stand);
  NoAnalysis analysis;
  MemoryRecorder recorder;
  std::atomic<bool> stop{false};
  Runner runner(stand, stand, analysis, recorder, pacer, stop);
  const RunResult r = runner.run(plan);
  EXPECT_EQ(r.outcome, RunOutcome::kCompleted) << r.reason;
  return recorder.samples;
}

void expect_same_samples(const std::vector<SampleRow>& a, const std::vector<SampleRow>& b) {
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].time_s, b[i].time_s) << i;
    EXPECT_EQ(a[i].cycler_current_a, b[i].cycler_current_a) << i;
    EXPECT_EQ(a[i].battery_current_a, b[i].battery_current_a) << i;
    for (std::size_t p = 0; p < a[i].pack_voltage_v.size(); ++p) {  // unused packs are NaN in both
      if (!(std::isnan(a[i].pack_voltage_v[p]) && std::isnan(b[i].pack_voltage_v[p]))) {
        EXPECT_EQ(a[i].pack_voltage_v[p], b[i].pack_voltage_v[p]) << i << " pack " << p;
      }
    }
    EXPECT_EQ(a[i].relay_closed, b[i].relay_closed) << i;
  }
}

TEST_F(OrchestratorTest, FourRunsInLockstepRecordWhatEachRecordsAlone) {
  const std::vector<RunPlan> plans = {constant_plan(20, 30), parasitic_plan(20, 30, 10, 10),
                                      parasitic_plan(25, 20, 5, 5), parasitic_plan(15, 30, 20, 1)};
  Orchestrator o(pacer, stop_all);
  for (std::size_t k = 0; k < plans.size(); ++k) o.add(run_on(k, plans[k]));
  const auto results = o.run();
  ASSERT_EQ(results.size(), 4u);
  for (std::size_t k = 0; k < plans.size(); ++k) {
    EXPECT_EQ(results[k].outcome, RunOutcome::kCompleted) << k << ": " << results[k].reason;
    EXPECT_EQ(results[k].state, RunState::kFinished);
    expect_same_samples(channels[k]->recorder.samples, alone(plans[k]));
    EXPECT_FALSE(channels[k]->stand.output_on);
    EXPECT_TRUE(std::isinf(channels[k]->stand.R_p_ohm)) << "relays left closed on channel " << k;
  }
  // One clock for all: the longest run's ticks (300) and its stop check, not the sum.
  EXPECT_LT(pacer.ticks, 300 + 20);
  EXPECT_EQ(o.stats().most_runs, 4u);
}

TEST_F(OrchestratorTest, ChannelsOnOneLinkAreCarriedTogether) {
  FakeLink link;
  Orchestrator o(pacer, stop_all);
  for (std::size_t k = 0; k < 3; ++k) {
    o.add(run_on(k, constant_plan(20, 5)));
    channel(k).stand.link = &link;
  }
  o.add(run_on(3, constant_plan(20, 5)));  // no link: its calls go one by one
  const auto results = o.run();
  for (const auto& r : results) EXPECT_EQ(r.outcome, RunOutcome::kCompleted) << r.reason;
  // Each tick: one batch of the three set points, one of the three readings.
  ASSERT_GT(link.batches, 80);
  EXPECT_EQ(std::count(link.batch_sizes.begin(), link.batch_sizes.end(), 3u),
            static_cast<long>(link.batch_sizes.size()));
  EXPECT_EQ(o.stats().device_batches, link.batches);
}

TEST_F(OrchestratorTest, ALostLinkFailsItsRunAlone) {
  Orchestrator o(pacer, stop_all);
  for (std::size_t k = 0; k < 3; ++k) o.add(run_on(k, parasitic_plan(20, 20, 5, 10)));
  channel(1).stand.lose_link_at_tick = 50;  // max_reconnects 0: the run ends
  const auto results = o.run();
  EXPECT_EQ(results[1].outcome, RunOutcome::kFailed);
  EXPECT_THAT(results[1].reason, HasSubstr("connection reset"));
  EXPECT_FALSE(channel(1).stand.output_on);
  EXPECT_TRUE(std::isinf(channel(1).stand.R_p_ohm));
  for (std::size_t k : {0u, 2u}) {
    EXPECT_EQ(results[k].outcome, RunOutcome::kCompleted) << results[k].reason;
    EXPECT_EQ(channel(k).recorder.samples.size(), 200u);
  }
}

TEST_F(OrchestratorTest, AFailedSharedLinkFailsTheRunsOnItOnly) {
  FakeLink link;
  Orchestrator o(pacer, stop_all);
  for (std::size_t k = 0; k < 3; ++k) o.add(run_on(k, constant_plan(20, 20)));
  channel(0).stand.link = &link;
  channel(1).stand.link = &link;
  pacer.at_tick = [&](long tick) {
    if (tick == 40) link.fail = true;
  };
  const auto results = o.run();
  for (std::size_t k : {0u, 1u}) {
    EXPECT_EQ(results[k].outcome, RunOutcome::kFailed) << k;
    EXPECT_THAT(results[k].reason, HasSubstr("connection reset"));
    EXPECT_FALSE(channel(k).stand.output_on) << k;  // output_off is the cycler's own call, not the failed batch
  }
  EXPECT_EQ(results[2].outcome, RunOutcome::kCompleted) << results[2].reason;
  EXPECT_EQ(channel(2).recorder.samples.size(), 200u);
}

TEST_F(OrchestratorTest, StoppingOneRunLeavesTheOthersRunning) {
  Orchestrator o(pacer, stop_all);
  for (std::size_t k = 0; k < 3; ++k) o.add(run_on(k, parasitic_plan(20, 20, 5, 10)));
  pacer.at_tick = [&](long tick) {
    if (tick == 80) o.stop(2);
  };
  const auto results = o.run();
  EXPECT_EQ(results[2].outcome, RunOutcome::kAborted);
  EXPECT_THAT(results[2].reason, HasSubstr("operator stop"));
  EXPECT_FALSE(channel(2).stand.output_on);
  EXPECT_TRUE(std::isinf(channel(2).stand.R_p_ohm)) << "the stopped run's resistor is still across its string";
  EXPECT_LT(channel(2).recorder.samples.size(), 100u);
  for (std::size_t k : {0u, 1u}) {
    EXPECT_EQ(results[k].outcome, RunOutcome::kCompleted) << results[k].reason;
    EXPECT_EQ(channel(k).recorder.samples.size(), 200u);
  }
}

TEST_F(OrchestratorTest, OneRunAtItsLimitsEndsAloneAndTheOthersGoOn) {
  Orchestrator o(pacer, stop_all);
  for (std::size_t k = 0; k < 3; ++k) o.add(run_on(k, constant_plan(20, 20)));
  channel(0).stand.charge_from_read = 30;  // charged by someone else: beyond the experiment's limits
  // Channel 1 draws more than its limit allows.
  RunPlan over = constant_plan(20, 20);
  over.limits.max_discharge_current_a = 30;
  over.parasitic.push_back({4, 1, std::nullopt});  // 1 ohm adds about 40 A
  o.add(run_on(3, over));
  const auto results = o.run();
  EXPECT_EQ(results[0].outcome, RunOutcome::kFailed);
  EXPECT_THAT(results[0].reason, HasSubstr("charge current"));
  EXPECT_EQ(results[3].outcome, RunOutcome::kFailed);
  EXPECT_THAT(results[3].reason, HasSubstr("above the 30.0 A limit"));
  EXPECT_TRUE(std::isinf(channel(3).stand.R_p_ohm));
  for (std::size_t k : {1u, 2u}) {
    EXPECT_EQ(results[k].outcome, RunOutcome::kCompleted) << results[k].reason;
    EXPECT_EQ(channel(k).recorder.samples.size(), 200u);
  }
}

TEST_F(OrchestratorTest, StopAllStopsEveryRunSafely) {
  Orchestrator o(pacer, stop_all);
  for (std::size_t k = 0; k < 4; ++k) o.add(run_on(k, parasitic_plan(20, 20, 2, 5)));
  pacer.at_tick = [&](long tick) {
    if (tick == 50) stop_all.store(true);
  };
  const auto results = o.run();
  for (std::size_t k = 0; k < 4; ++k) {
    EXPECT_EQ(results[k].outcome, RunOutcome::kAborted) << k;
    EXPECT_FALSE(channel(k).stand.output_on) << k;
    EXPECT_TRUE(std::isinf(channel(k).stand.R_p_ohm)) << k;
  }
}

TEST_F(OrchestratorTest, ARunEndingCanHandItsChannelToTheNext) {
  Orchestrator o(pacer, stop_all);
  std::vector<std::string> order;
  // Two channels, three experiments: the third starts on whichever frees first.
  auto add = [&](std::size_t index, std::size_t ch, RunPlan plan) {
    OrchestratedRun r = run_on(ch, std::move(plan));
    r.name = fmt::format("experiment {}", index);
    r.on_end = [&order, index, ch, &o, this](const RunResult& res) {
      order.push_back(fmt::format("{} ended on {}: {}", index, ch, to_string(res.outcome)));
      if (index == 1) {
        OrchestratedRun next = run_on(4 + ch, constant_plan(10, 3));  // a fresh string on the freed channel
        next.on_end = [&order](const RunResult& r2) { order.push_back(fmt::format("2 ended: {}", to_string(r2.outcome))); };
        o.add(std::move(next));
      }
    };
    o.add(std::move(r));
  };
  add(0, 0, constant_plan(10, 10));
  add(1, 1, constant_plan(10, 4));
  const auto results = o.run();
  ASSERT_EQ(results.size(), 3u);
  for (const auto& r : results) EXPECT_EQ(r.outcome, RunOutcome::kCompleted) << r.reason;
  ASSERT_EQ(order.size(), 3u);
  EXPECT_EQ(order[0], "1 ended on 1: completed");
  EXPECT_EQ(order[1], "2 ended: completed");  // 4 s after the first channel freed, before the 10 s run ends
  EXPECT_EQ(order[2], "0 ended on 0: completed");
}

}  // namespace
}  // namespace hilstand

namespace hilstand {
namespace {

using namespace fakes;

// Hours of ticks, alone and through the orchestrator: every await that
// completes at once returns before the next, so the stack does not grow with
// the run's length (under AddressSanitizer, without tail calls, it did).
TEST(LongRuns, TwoHoursOfTicksAloneAndInTheLoopKeepTheStackFlat) {
  const RunPlan plan = constant_plan(1.0, 7200);
  EXPECT_EQ(alone(plan).size(), 72000u);
  struct OneClock : Pacer {
    std::vector<FakeStand*> stands;
    std::chrono::nanoseconds wait_for_tick(long) override {
      for (auto* s : stands) s->advance(0.1);
      return {};
    }
    bool real_time() const override { return false; }
  } clock;
  std::atomic<bool> stop_all{false};
  Orchestrator o(clock, stop_all);
  std::vector<std::unique_ptr<FakeStand>> stands;
  std::vector<std::unique_ptr<NoAnalysis>> analyses;
  std::vector<std::unique_ptr<MemoryRecorder>> recorders;
  for (int k = 0; k < 2; ++k) {
    stands.push_back(std::make_unique<FakeStand>());
    analyses.push_back(std::make_unique<NoAnalysis>());
    recorders.push_back(std::make_unique<MemoryRecorder>());
    clock.stands.push_back(stands.back().get());
    OrchestratedRun r;
    r.cycler = stands.back().get();
    r.load = stands.back().get();
    r.analysis = analyses.back().get();
    r.recorder = recorders.back().get();
    r.plan = plan;
    o.add(std::move(r));
  }
  for (const auto& r : o.run()) EXPECT_EQ(r.outcome, RunOutcome::kCompleted) << r.reason;
  for (const auto& rec : recorders) EXPECT_EQ(rec->samples.size(), 72000u);
}

}  // namespace
}  // namespace hilstand

namespace hilstand {
namespace {

using namespace fakes;

// An analysis whose last prediction is still being made for `busy_ticks`
// finish() calls' worth of polls: the run waits for it tick by tick.
struct SlowToFinish : NoAnalysis {
  int busy_polls = 0;
  mutable int polls = 0;
  bool finished = false;
  bool predicting() const override { return ++polls <= busy_polls; }
  AnalysisOutput finish() override {
    finished = true;
    return {};
  }
};

TEST_F(OrchestratorTest, ARunWaitingForItsLastPredictionDoesNotHoldTheOthers) {
  SlowToFinish slow;
  slow.busy_polls = 50;  // five seconds of ticks
  Orchestrator o(pacer, stop_all);
  OrchestratedRun short_run = run_on(0, constant_plan(20, 2));
  short_run.analysis = &slow;
  o.add(std::move(short_run));
  o.add(run_on(1, constant_plan(20, 10)));
  long ticks_when_finished = -1;
  pacer.at_tick = [&](long tick) {
    if (slow.finished && ticks_when_finished < 0) ticks_when_finished = tick;
  };
  const auto results = o.run();
  EXPECT_EQ(results[0].outcome, RunOutcome::kCompleted) << results[0].reason;
  EXPECT_EQ(results[1].outcome, RunOutcome::kCompleted) << results[1].reason;
  EXPECT_TRUE(slow.finished);
  // 2 s of profile, the stop check, then 5 s waited a tick at a time; the other run had every tick meanwhile.
  EXPECT_GT(ticks_when_finished, 20 + 50);
  EXPECT_EQ(channel(1).recorder.samples.size(), 100u);
  EXPECT_EQ(channel(0).recorder.samples.size(), 20u);
}

}  // namespace
}  // namespace hilstand
