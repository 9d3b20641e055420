#include "runner/runner.h"

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>

#include "model/battery_file.h"
#include "model/battery_string.h"
#include "runner/fake_stand.h"

namespace hilstand {
namespace {

using namespace fakes;

using ::testing::HasSubstr;

struct RunnerTest : ::testing::Test {
  FakeStand stand;
  VirtualPacer pacer{stand};
  MemoryRecorder recorder;
  NoAnalysis analysis;
  std::atomic<bool> stop{false};
  Runner runner{stand, stand, analysis, recorder, pacer, stop};

  void expect_left_safe() {
    EXPECT_FALSE(stand.output_on);
    EXPECT_EQ(stand.R_p_ohm, BatteryString::kOpen);
    EXPECT_EQ(stand.calls.back(), "open");
  }
};

TEST_F(RunnerTest, ReplaysTheWholeProfileAndFinishes) {
  const RunResult r = runner.run(constant_plan(20, 60));
  EXPECT_EQ(r.outcome, RunOutcome::kCompleted);
  EXPECT_EQ(r.state, RunState::kFinished);
  EXPECT_TRUE(r.data_complete);
  EXPECT_EQ(recorder.samples.size(), 600u);
  EXPECT_EQ(recorder.final_samples.size(), 1u);  // after the stop
  EXPECT_EQ(analysis.samples, 601);              // every sample, the final one too
  EXPECT_NEAR(recorder.samples.back().time_s, 60.0, 1e-9);
  EXPECT_GE(recorder.flushes, 1);
  // Relays opened and limits programmed before current flowed.
  ASSERT_GE(stand.calls.size(), 3u);
  EXPECT_EQ(stand.calls[0], "open");
  EXPECT_THAT(stand.calls[1], HasSubstr("limits 33.0"));
  EXPECT_EQ(stand.calls[2], "start");
  expect_left_safe();
}

RunPlan waveform_plan(double current_a, double duration_s) {
  RunPlan plan = constant_plan(current_a, duration_s);
  plan.waveform = true;
  return plan;
}

TEST_F(RunnerTest, AWaveformIsHandedOverWholeAndPlaysOnTheCyclersClockWithoutSetPoints) {
  const RunResult r = runner.run(waveform_plan(20, 10));
  EXPECT_EQ(r.outcome, RunOutcome::kCompleted) << r.reason;
  EXPECT_EQ(r.end_kind, EndKind::kPlannedEnd) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("waveform played to its end (10.0 s on the cycler's clock)"));
  ASSERT_TRUE(stand.wave.has_value());
  EXPECT_EQ(stand.wave->current_a.size(), 100u);  // one sample a tick
  EXPECT_DOUBLE_EQ(stand.wave->string_end_min_v, 2 * 17.0);  // each pack's cut-off, summed
  EXPECT_EQ(stand.set_points, 0);
  EXPECT_EQ(std::count(stand.calls.begin(), stand.calls.end(), "start"), 0);
  ASSERT_EQ(recorder.samples.size(), 100u);
  EXPECT_NEAR(recorder.samples.back().time_s, 10.0, 1e-9);
  EXPECT_NEAR(recorder.samples[50].set_current_a, 20.0, 1e-12);
  expect_left_safe();
}

TEST_F(RunnerTest, AWaveformRunsRelayScheduleAndSamplesFollowTheCyclersTestTime) {
  stand.clock_rate = 0.8;  // the cycler's clock runs slower than ours
  RunPlan plan = waveform_plan(20, 10);
  plan.parasitic = {{2.0, 5.0, std::nullopt}};
  const RunResult r = runner.run(plan);
  EXPECT_EQ(r.outcome, RunOutcome::kCompleted) << r.reason;
  EXPECT_EQ(recorder.samples.size(), 125u);  // 10 s of the cycler's clock took 12.5 s of ours
  for (std::size_t k = 0; k < recorder.samples.size(); ++k) {
    EXPECT_NEAR(recorder.samples[k].time_s, 0.08 * static_cast<double>(k + 1), 1e-9) << k;
  }
  // Connected at 2 s of the cycler's clock: 25 readings in, not 20.
  for (const auto& e : recorder.events) {
    if (e.kind == EventKind::kRelaySwitch) {
      EXPECT_NEAR(e.time_s, 2.0, 1e-9);
    }
  }
  EXPECT_FALSE(recorder.samples[23].relay_closed);
  EXPECT_TRUE(recorder.samples[25].relay_closed);
}

TEST_F(RunnerTest, AWaveformOnACyclerClockFarBehindOursEndsTheRunAtTheBound) {
  stand.clock_rate = 0.5;
  const RunResult r = runner.run(waveform_plan(20, 10));
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kClockFault) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("had not ended the 10.0 s waveform within 15.0 s of the controller's clock (its own "
                                  "test time is 7.5 s)"));
  expect_left_safe();
}

TEST_F(RunnerTest, AWaveformWhoseTestTimeGoesBackEndsTheRun) {
  stand.clock_back_at_read = 30;
  const RunResult r = runner.run(waveform_plan(20, 10));
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kClockFault) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("the cycler's test time went from"));
  EXPECT_EQ(recorder.samples.size(), 29u);  // the reading that went back is not believed
  expect_left_safe();
}

TEST_F(RunnerTest, AWaveformWhoseTestTimeStandsStillEndsTheRun) {
  stand.clock_stall_from_read = 30;
  const RunResult r = runner.run(waveform_plan(20, 10));
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kClockFault) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("stood at 3.00 s for 20 readings"));
  EXPECT_EQ(recorder.samples.size(), 30u);  // the repeated readings were not recorded again
  expect_left_safe();
}

TEST_F(RunnerTest, AWaveformTheCyclerEndsEarlyFailsTheRun) {
  stand.end_at_read = 40;
  const RunResult r = runner.run(waveform_plan(20, 10));
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kCyclerEnded) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("the cycler ended the waveform at 4.0 s of 10.0 s (Stat 4, RF1 31, RF2 193)"));
  expect_left_safe();
}

TEST_F(RunnerTest, SwitchesTheParasiticLoadOnSchedule) {
  RunPlan plan = constant_plan(20, 30);
  plan.parasitic = {{10.0, 5.0, 20.0}};
  runner.run(plan);
  const auto& before = recorder.samples[90];  // at 9.1 s..: taken after the interval starting at 9.0 s
  const auto& during = recorder.samples[150];
  const auto& after = recorder.samples[250];
  EXPECT_NEAR(before.battery_current_a, 20.0, 1e-9);
  EXPECT_NEAR(during.battery_current_a - during.cycler_current_a, during.string_voltage_v / 5.0, 1e-9);
  EXPECT_EQ(during.parasitic_resistance_ohm, 5.0);
  EXPECT_TRUE(during.relay_closed);
  EXPECT_NEAR(after.battery_current_a, 20.0, 1e-9);
  EXPECT_TRUE(recorder.has_event(EventKind::kRelaySwitch));
  expect_left_safe();
}

TEST_F(RunnerTest, PackCutoffEndsTheRunAsPlanned) {
  const RunResult r = runner.run(constant_plan(80, 2000));
  EXPECT_EQ(r.outcome, RunOutcome::kCompleted);
  EXPECT_TRUE(r.reached_cutoff);
  EXPECT_EQ(r.state, RunState::kFinished);
  EXPECT_EQ(r.end_kind, EndKind::kCutoff) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("reached"));
  EXPECT_LE(std::min(recorder.samples.back().pack_voltage_v[0], recorder.samples.back().pack_voltage_v[1]), 17.0);
  EXPECT_GT(recorder.samples[recorder.samples.size() - 2].pack_voltage_v[0], 17.0);  // within one sample
  EXPECT_TRUE(recorder.has_event(EventKind::kCutoff));
  expect_left_safe();
}

TEST_F(RunnerTest, OperatorStopAborts) {
  pacer.stop_at_tick_flag = &stop;
  pacer.stop_tick = 50;
  const RunResult r = runner.run(constant_plan(20, 60));
  EXPECT_EQ(r.outcome, RunOutcome::kAborted);
  EXPECT_EQ(r.state, RunState::kAborted);
  EXPECT_EQ(recorder.samples.size(), 50u);
  EXPECT_TRUE(r.data_complete);
  expect_left_safe();
}

TEST_F(RunnerTest, DeviceErrorFailsTheRunSafely) {
  stand.fail_read_at_tick = 20;
  const RunResult r = runner.run(constant_plan(20, 60));
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.state, RunState::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kDeviceError) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("garbage reply"));
  expect_left_safe();
}

TEST_F(RunnerTest, LostLinkAbortsWithoutReconnects) {
  stand.lose_link_at_tick = 20;
  const RunResult r = runner.run(constant_plan(20, 60));
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kDeviceError) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("connection reset"));
  expect_left_safe();
}

TEST_F(RunnerTest, LostLinkReconnectsAndResumesWhenConfigured) {
  stand.lose_link_at_tick = 20;
  RunPlan plan = constant_plan(20, 60);
  plan.max_reconnects = 3;
  const RunResult r = runner.run(plan);
  EXPECT_EQ(r.outcome, RunOutcome::kCompleted);
  EXPECT_EQ(r.reconnects, 1);
  EXPECT_TRUE(recorder.has_event(EventKind::kReconnect));
  EXPECT_EQ(recorder.samples.size(), 599u);  // the lost reading is missing, and said so
  expect_left_safe();
}

TEST_F(RunnerTest, StoreFailureIsNeverReportedAsSuccess) {
  recorder.fail_after_samples = 100;
  const RunResult r = runner.run(constant_plan(20, 60));
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_FALSE(r.data_complete);
  EXPECT_EQ(r.end_kind, EndKind::kStoreError) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("store"));
  EXPECT_THAT(r.reason, HasSubstr("disk I/O error"));
  expect_left_safe();
}

TEST_F(RunnerTest, ThrottleRejectionIsCountedAndTheRunGoesOn) {
  stand.too_fast_at_tick = 30;
  const RunResult r = runner.run(constant_plan(20, 10));
  EXPECT_EQ(r.outcome, RunOutcome::kCompleted);
  EXPECT_EQ(r.throttle_rejections, 1);
  EXPECT_TRUE(recorder.has_event(EventKind::kThrottleRejection));
}

TEST_F(RunnerTest, CyclerEndingTheTestStopsTheRun) {
  stand.status = ChannelStatus::kEnded;  // suspended by its watchdog, say
  stand.status_detail = "Stat 3, RF1 30, RF2 194";
  const RunResult r = runner.run(constant_plan(20, 10));
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kCyclerEnded) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("(Stat 3, RF1 30, RF2 194)"));
  expect_left_safe();
}

TEST_F(RunnerTest, StandWithoutEnoughAuxInputsIsRefusedBeforeCurrentFlows) {
  RunPlan plan = constant_plan(20, 10);
  plan.packs = 3;  // needs 4 aux inputs, the fake has 3
  const RunResult r = runner.run(plan);
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kDeviceError) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("auxiliary inputs"));
  EXPECT_TRUE(std::find(stand.calls.begin(), stand.calls.end(), "start") == stand.calls.end());
  expect_left_safe();
}

// --- The stand cross-checked, not believed -------------------------------------

struct CrossCheck : RunnerTest {};

TEST_F(CrossCheck, ARelayStuckClosedMakesTheStopUnsafe) {
  stand.R_p_ohm = 10.0;  // closed before the run, and stuck: opening it does nothing
  stand.relay_stuck = true;
  const RunResult r = runner.run(constant_plan(20, 10));
  EXPECT_EQ(r.outcome, RunOutcome::kUnsafeStop);
  EXPECT_TRUE(r.left_unsafe);
  EXPECT_EQ(r.state, RunState::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kCrossCheck) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("UNSAFE STOP"));
  EXPECT_THAT(r.reason, HasSubstr("stuck closed"));
  EXPECT_FALSE(stand.output_on);
}

TEST_F(CrossCheck, ARelayThatDoesNotCloseFailsTheRunOnTheCurrentBalance) {
  stand.relay_stuck = true;  // open, and stays so
  RunPlan plan = constant_plan(20, 10);
  plan.parasitic = {{2.0, 5.0, std::nullopt}};
  const RunResult r = runner.run(plan);
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kCrossCheck) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("current balance"));
  EXPECT_THAT(r.reason, HasSubstr("draws no current"));
  EXPECT_LT(recorder.samples.size(), 40u);  // within the debounce of the switch at 2 s
  expect_left_safe();
}

TEST_F(CrossCheck, ARelayClosedBehindOurBackFailsTheRun) {
  stand.sneak_close_at_read = 30;  // another client closes 1 ohm across the string at 3 s
  const RunResult r = runner.run(constant_plan(20, 10));
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kCrossCheck) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("a resistor we did not connect"));
  EXPECT_LT(recorder.samples.size(), 40u);
  expect_left_safe();
}

TEST_F(CrossCheck, ACyclerNotFollowingItsSetPointFailsTheRun) {
  stand.ignore_setpoints = true;  // stays at the 0 A of t = 0
  RunPlan plan = constant_plan(20, 10);
  plan.profile.value[0] = 0;
  const RunResult r = runner.run(plan);
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kCrossCheck) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("does not follow its set point"));
  EXPECT_LE(recorder.samples.size(), 12u);  // the debounce: 1 s
  expect_left_safe();
}

TEST_F(CrossCheck, SetPointsSlippingInBetweenOursFailTheRun) {
  stand.foreign_every_reads = 7;  // never two in a row: no debounce would see it
  const RunResult r = runner.run(constant_plan(20, 60));
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kCrossCheck) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("more than 5 readings off it"));
  EXPECT_EQ(recorder.samples.size(), 42u);  // the 6th outlier, at read 42
  expect_left_safe();
}

TEST_F(CrossCheck, NonFiniteReadingFailsTheRunNamingIt) {
  stand.bad_pack1_from_read = 20;
  stand.bad_pack1_v = std::numeric_limits<double>::quiet_NaN();
  const RunResult r = runner.run(constant_plan(20, 10));
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kImplausibleReading) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("pack 1 voltage (aux input 1) is not a number"));
  expect_left_safe();
}

TEST_F(CrossCheck, NegativePackVoltageIsNeverACutoff) {
  stand.bad_pack1_from_read = 20;
  stand.bad_pack1_v = -0.2;
  const RunResult r = runner.run(constant_plan(20, 10));
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_FALSE(r.reached_cutoff);
  EXPECT_EQ(r.end_kind, EndKind::kImplausibleReading) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("pack 1 voltage -0.200 V"));
  EXPECT_FALSE(recorder.has_event(EventKind::kCutoff));
}

TEST_F(CrossCheck, PackVoltageAboveItsLimitFailsTheRun) {
  stand.bad_pack1_from_read = 20;
  stand.bad_pack1_v = 25.0;
  const RunResult r = runner.run(constant_plan(20, 10));
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kImplausibleReading) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("outside 0..21.25 V"));
}

TEST_F(CrossCheck, ChargeCurrentWhenTheExperimentAllowsNoneFailsTheRun) {
  stand.charge_from_read = 20;
  const RunResult r = runner.run(constant_plan(20, 10));
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kImplausibleReading) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("charge current 5.00 A"));
  expect_left_safe();
}

TEST_F(CrossCheck, ThrottleStormEndsTheRunAfterTheStatedBound) {
  stand.too_fast_from_tick = 20;
  const RunResult r = runner.run(constant_plan(20, 60));
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kCyclerRefused) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("throttle storm"));
  EXPECT_EQ(r.throttle_rejections, PlausibilitySettings{}.max_throttle_rejections + 1);
  expect_left_safe();
}

TEST_F(CrossCheck, TicksTooLateToHold10HzEndARealTimeRun) {
  pacer.pretend_real_time = true;
  pacer.late_from_tick = 30;
  const RunResult r = runner.run(constant_plan(20, 60));
  EXPECT_EQ(r.outcome, RunOutcome::kFailed);
  EXPECT_EQ(r.end_kind, EndKind::kLateTick) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("too slow to hold 10 Hz"));
  EXPECT_EQ(r.ticks, 29 + PlausibilitySettings{}.max_late_ticks);  // the 11th late tick is not read
  expect_left_safe();
}

// Procedures (common/procedure.h): steps with stop conditions, played by the runner.
StopCondition lasting(double s) { return {StopCondition::Kind::kDuration, s}; }

ProcedureStep current_step(std::string name, double a, std::vector<StopCondition> until) {
  ProcedureStep s;
  s.name = std::move(name);
  s.kind = ProcedureStep::Kind::kCurrent;
  s.current_a = a;
  s.until = std::move(until);
  return s;
}

ProcedureStep rest_step(std::string name, double seconds) {
  ProcedureStep s;
  s.name = std::move(name);
  s.kind = ProcedureStep::Kind::kRest;
  s.until = {lasting(seconds)};
  return s;
}

RunPlan procedure_plan(Procedure p) {
  RunPlan plan;
  plan.procedure = std::move(p);
  return plan;
}

// The set point the runner sent for the interval ending at time t.
double set_at(const MemoryRecorder& r, double t_s) {
  for (const auto& s : r.samples) {
    if (std::abs(s.time_s - t_s) < 1e-6) return s.set_current_a;
  }
  ADD_FAILURE() << "no sample at " << t_s << " s";
  return std::numeric_limits<double>::quiet_NaN();
}

TEST_F(RunnerTest, ProcedurePlaysItsStepsInOrderAndRecordsWhyEachEnded) {
  Procedure p;
  p.steps.push_back(current_step("discharge", 30, {{StopCondition::Kind::kPackVoltageBelow, 20.0}, lasting(3600)}));
  p.steps.push_back(rest_step("relax", 20));
  ProcedureStep pulses;
  pulses.name = "pulses";
  pulses.kind = ProcedureStep::Kind::kPulses;
  pulses.high_a = 40;
  pulses.low_a = 5;
  pulses.high_s = 2;
  pulses.low_s = 3;
  pulses.count = 4;
  pulses.until = {lasting(600)};
  p.steps.push_back(pulses);
  const RunResult r = runner.run(procedure_plan(p));
  EXPECT_EQ(r.outcome, RunOutcome::kCompleted) << r.reason;
  EXPECT_FALSE(r.reached_cutoff);
  EXPECT_EQ(r.end_kind, EndKind::kPlannedEnd) << to_string(r.end_kind);
  EXPECT_THAT(r.reason, HasSubstr("procedure done: 3 step(s)"));
  ASSERT_EQ(recorder.steps.size(), 3u);
  const StepRow& d = recorder.steps[0];
  EXPECT_EQ(d.index, 1);
  EXPECT_EQ(d.name, "discharge");
  EXPECT_EQ(d.kind, ProcedureStep::Kind::kCurrent);
  EXPECT_EQ(d.started_s, 0.0);
  EXPECT_EQ(d.end_reason, "pack voltage <= 20 V");
  // It ended on the first reading at or below 20 V, and not before.
  const SampleRow* end = nullptr;
  for (const auto& s : recorder.samples) {
    if (std::abs(s.time_s - d.ended_s) < 1e-9) end = &s;
    if (s.time_s < d.ended_s - 1e-9) {
      ASSERT_GT(std::min(s.pack_voltage_v[0], s.pack_voltage_v[1]), 20.0);
    }
  }
  ASSERT_NE(end, nullptr);
  EXPECT_LE(std::min(end->pack_voltage_v[0], end->pack_voltage_v[1]), 20.0);
  EXPECT_NEAR(d.charge_c, 30.0 * d.ended_s, 1e-6);
  const StepRow& rest = recorder.steps[1];
  EXPECT_EQ(rest.started_s, d.ended_s);
  EXPECT_NEAR(rest.ended_s - rest.started_s, 20.0, 1e-6);
  EXPECT_EQ(rest.end_reason, "duration 20 s");
  EXPECT_NEAR(rest.charge_c, 0.0, 1e-9);
  EXPECT_EQ(set_at(recorder, rest.started_s + 5.0), 0.0);
  const StepRow& pu = recorder.steps[2];
  EXPECT_EQ(pu.end_reason, "4 pulses done");
  EXPECT_NEAR(pu.ended_s - pu.started_s, 20.0, 1e-6);
  // 2 s high then 3 s low, four times: the set point in force over (t - 0.1, t].
  EXPECT_EQ(set_at(recorder, pu.started_s + 0.1), 40.0);
  EXPECT_EQ(set_at(recorder, pu.started_s + 2.0), 40.0);
  EXPECT_EQ(set_at(recorder, pu.started_s + 2.1), 5.0);
  EXPECT_EQ(set_at(recorder, pu.started_s + 5.1), 40.0);
  EXPECT_EQ(set_at(recorder, pu.started_s + 20.0), 5.0);
  EXPECT_NEAR(pu.charge_c, 4 * (40.0 * 2 + 5.0 * 3), 1e-6);
  EXPECT_NEAR(recorder.samples.back().time_s, pu.ended_s, 1e-9);
  // Each step's beginning is an event, with what ends it.
  int begun = 0;
  for (const auto& e : recorder.events) {
    if (e.kind != EventKind::kStep) continue;
    ++begun;
    if (begun == 1) {
      EXPECT_EQ(e.detail, "step 1 'discharge' (current) until pack voltage <= 20 V or duration 3600 s");
    }
  }
  EXPECT_EQ(begun, 3);
  expect_left_safe();
}

TEST_F(RunnerTest, ALoopEndsOnItsOwnConditionAndTheProcedureGoesOn) {
  Procedure p;
  ProcedureLoop loop;
  loop.name = "pulse train";
  loop.repeat = 50;
  loop.until = {{StopCondition::Kind::kCharge, 3000.0}};  // 100 s of 30 A: ends inside the 4th pass
  loop.first_step = 0;
  p.loops.push_back(loop);
  for (int pass = 0; pass < loop.repeat; ++pass) {
    ProcedureStep on = current_step(fmt::format("on {}", pass + 1), 30, {lasting(30)});
    on.loops = {0};
    ProcedureStep off = rest_step(fmt::format("off {}", pass + 1), 10);
    off.loops = {0};
    p.steps.push_back(on);
    p.steps.push_back(off);
  }
  p.loops[0].end_step = p.steps.size();
  p.steps.push_back(rest_step("after", 5));
  const RunResult r = runner.run(procedure_plan(p));
  EXPECT_EQ(r.outcome, RunOutcome::kCompleted) << r.reason;
  ASSERT_EQ(recorder.steps.size(), 8u);  // on/off three times, the fourth "on", then "after"
  EXPECT_EQ(recorder.steps[6].name, "on 4");
  EXPECT_EQ(recorder.steps[6].end_reason, "loop 'pulse train' ended: charge 0.833333 Ah");
  EXPECT_NEAR(recorder.steps[6].ended_s, 3 * 40.0 + 10.0, 1e-6);
  EXPECT_EQ(recorder.steps[7].name, "after");
  EXPECT_NEAR(recorder.steps[7].ended_s - recorder.steps[7].started_s, 5.0, 1e-6);
}

TEST_F(RunnerTest, APowerStepHoldsThePowerAsTheVoltageFalls) {
  Procedure p;
  ProcedureStep w;
  w.name = "constant power";
  w.kind = ProcedureStep::Kind::kPower;
  w.power_w = 800;
  w.until = {lasting(120)};
  p.steps.push_back(w);
  runner.run(procedure_plan(p));
  ASSERT_EQ(recorder.samples.size(), 1200u);
  // Each set point is the power over the last reading's voltage.
  for (std::size_t k = 1; k < recorder.samples.size(); ++k) {
    EXPECT_NEAR(recorder.samples[k].set_current_a * recorder.samples[k - 1].string_voltage_v, 800.0, 1e-6);
  }
  // Before the first reading: the highest the string may have, so the smallest current.
  EXPECT_NEAR(recorder.samples[0].set_current_a, 800.0 / (2 * 21.25), 1e-9);
}

TEST_F(RunnerTest, TheCutOffEndsAProcedureInsideAStepAndThatStepSaysSo) {
  Procedure p;
  p.steps.push_back(current_step("deep", 90, {lasting(4 * 3600)}));
  p.steps.push_back(rest_step("never", 60));
  const RunResult r = runner.run(procedure_plan(p));
  EXPECT_EQ(r.outcome, RunOutcome::kCompleted);
  EXPECT_TRUE(r.reached_cutoff);
  ASSERT_EQ(recorder.steps.size(), 1u);
  EXPECT_THAT(recorder.steps[0].end_reason, HasSubstr("run ended: pack"));
  EXPECT_THAT(recorder.steps[0].end_reason, HasSubstr("cut-off 17.00 V"));
  EXPECT_NEAR(recorder.steps[0].ended_s, recorder.samples.back().time_s, 1e-9);
  expect_left_safe();
}

TEST_F(RunnerTest, AnOperatorStopEndsTheStepInProgress) {
  pacer.stop_at_tick_flag = &stop;
  pacer.stop_tick = 150;
  Procedure p;
  p.steps.push_back(current_step("long", 10, {lasting(600)}));
  const RunResult r = runner.run(procedure_plan(p));
  EXPECT_EQ(r.outcome, RunOutcome::kAborted);
  ASSERT_EQ(recorder.steps.size(), 1u);
  EXPECT_THAT(recorder.steps[0].end_reason, HasSubstr("run ended: operator stop"));
  expect_left_safe();
}

TEST_F(RunnerTest, ChargeAndVoltageConditionsEndAStepOnTheirSample) {
  Procedure p;
  p.steps.push_back(current_step("ten amps", 10, {{StopCondition::Kind::kCharge, 100.0}, lasting(600)}));
  p.steps.push_back(current_step("string", 50, {{StopCondition::Kind::kStringVoltageBelow, 39.0}, lasting(3600)}));
  runner.run(procedure_plan(p));
  ASSERT_EQ(recorder.steps.size(), 2u);
  EXPECT_NEAR(recorder.steps[0].ended_s, 10.0, 1e-6);
  EXPECT_EQ(recorder.steps[0].end_reason, "charge 0.0277778 Ah");
  EXPECT_EQ(recorder.steps[1].end_reason, "string voltage <= 39 V");
}

}  // namespace
}  // namespace hilstand

namespace hilstand {
namespace {

using namespace fakes;
using ::testing::HasSubstr;
using ::testing::StartsWith;

// --- The record ends with the proof ----------------------------------------------

struct FinalState : RunnerTest {
  // The last state event, and that it is the last event of all.
  const EventRow& last_event() const { return recorder.events.back(); }
};

// An operator stop with a resistor across: a sample after output off and
// relays open (set point 0, relay open, no current), after the run's last
// sample, then "stopping: ..." and, last, "safe: ...".
TEST_F(FinalState, AnOperatorStopEndsWithASampleAndAStateEventShowingTheStandSafe) {
  pacer.stop_at_tick_flag = &stop;
  pacer.stop_tick = 50;
  RunPlan plan = constant_plan(20, 60);
  plan.parasitic = {{1.0, 5.0, std::nullopt}};
  const RunResult r = runner.run(plan);
  EXPECT_EQ(r.outcome, RunOutcome::kAborted);
  ASSERT_FALSE(recorder.samples.empty());
  EXPECT_TRUE(recorder.samples.back().relay_closed);  // the run's last sample: 5 ohm across
  ASSERT_EQ(recorder.final_samples.size(), 1u);
  const SampleRow& f = recorder.final_samples[0];
  EXPECT_GT(f.time_s, recorder.samples.back().time_s);
  EXPECT_FALSE(f.relay_closed);
  EXPECT_EQ(f.set_current_a, 0.0);
  EXPECT_NEAR(f.battery_current_a, 0.0, 0.5);
  EXPECT_NEAR(f.cycler_current_a, 0.0, 0.5);
  EXPECT_EQ(last_event().kind, EventKind::kStateChange);
  EXPECT_THAT(last_event().detail, StartsWith("safe: output off, relays open; final sample at"));
  EXPECT_NEAR(last_event().time_s, f.time_s, 1e-9);
  const auto& before = recorder.events[recorder.events.size() - 2];
  EXPECT_THAT(before.detail, StartsWith("stopping: operator stop"));
  EXPECT_EQ(analysis.samples, static_cast<int>(recorder.samples.size()) + 1);  // analysed like every sample
}

TEST_F(FinalState, TheEndOfTheProfileEndsTheSameWay) {
  RunPlan plan = constant_plan(20, 10);
  plan.parasitic = {{2.0, 5.0, std::nullopt}};
  const RunResult r = runner.run(plan);
  EXPECT_EQ(r.outcome, RunOutcome::kCompleted);
  ASSERT_EQ(recorder.final_samples.size(), 1u);
  EXPECT_FALSE(recorder.final_samples[0].relay_closed);
  EXPECT_NEAR(recorder.final_samples[0].battery_current_a, 0.0, 0.5);
  EXPECT_THAT(last_event().detail, StartsWith("safe: output off, relays open"));
}

// A stop the current balance shows unsafe ends with that said, last.
TEST_F(FinalState, AnUnsafeStopEndsWithTheUnsafeState) {
  stand.R_p_ohm = 10.0;
  stand.relay_stuck = true;
  const RunResult r = runner.run(constant_plan(20, 10));
  EXPECT_EQ(r.outcome, RunOutcome::kUnsafeStop);
  ASSERT_EQ(recorder.final_samples.size(), 1u);
  EXPECT_GT(recorder.final_samples[0].battery_current_a, 1.0);  // the stuck resistor's current, as measured
  EXPECT_EQ(last_event().kind, EventKind::kStateChange);
  EXPECT_THAT(last_event().detail, StartsWith("unsafe: after output off and all relays open"));
}

}  // namespace
}  // namespace hilstand
