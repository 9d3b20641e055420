// The three set-point sources (runner/set_point_source.h) without a stand:
// the set point each tick, the run's clock from each reading, and how each ends.
#include "runner/set_point_source.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <memory>

namespace hilstand {
namespace {

using ::testing::HasSubstr;

// A profile from 5 s to 15 s whose current is its own time in amperes.
RunPlan ramp_plan() {
  RunPlan plan;
  for (int k = 0; k <= 100; ++k) {
    plan.profile.time_s.push_back(5.0 + k / 10.0);
    plan.profile.value.push_back(5.0 + k / 10.0);
  }
  return plan;
}

StandReading at_test_time(double t_s, ChannelStatus status = ChannelStatus::kRunning) {
  StandReading r;
  r.test_time_s = t_s;
  r.status = status;
  return r;
}

TEST(ProfileReplay, SendsTheProfileFromItsStartOnTheControllersTicks) {
  const RunPlan plan = ramp_plan();
  const std::unique_ptr<SetPointSource> source = make_set_point_source(plan, nullptr);
  EXPECT_FALSE(source->cycler_plays());
  EXPECT_DOUBLE_EQ(source->total_s(), 10.0);
  EXPECT_EQ(source->ticks(), 100);
  EXPECT_DOUBLE_EQ(source->tick_start_s(30), 3.0);
  EXPECT_NEAR(source->next_set_point(3.0), 8.0, 1e-9);  // run time 3 s is the profile's 8 s
  const ReadingTime at = source->clock(at_test_time(123.0), 30);  // the cycler's test time is not the run's
  EXPECT_EQ(at.kind, ReadingTime::Kind::kSample);
  EXPECT_DOUBLE_EQ(at.time_s, 3.1);
  EXPECT_FALSE(at.set_point_a.has_value());
  EXPECT_TRUE(source->done(10.0).empty());
  const SourceEnd end = source->after_last_tick();
  EXPECT_TRUE(end.completed);
  EXPECT_EQ(end.reason, "profile done (10.0 s)");
}

TEST(WaveformOnCycler, FollowsTheCyclersTestTimeAndRecordsTheRowInForceHalfATickBack) {
  RunPlan plan = ramp_plan();
  plan.waveform = true;
  const std::unique_ptr<SetPointSource> source = make_set_point_source(plan, nullptr);
  EXPECT_TRUE(source->cycler_plays());
  EXPECT_EQ(source->ticks(), 150);  // 5 s of grace to see the cycler end it
  EXPECT_DOUBLE_EQ(source->tick_start_s(7), 0.0);
  const ReadingTime at = source->clock(at_test_time(2.0), 7);
  EXPECT_EQ(at.kind, ReadingTime::Kind::kSample);
  EXPECT_DOUBLE_EQ(at.time_s, 2.0);
  ASSERT_TRUE(at.set_point_a.has_value());
  EXPECT_NEAR(*at.set_point_a, 5.0 + 1.9, 1e-9);
  EXPECT_DOUBLE_EQ(source->tick_start_s(8), 2.0);  // the next tick starts on the cycler's clock
  EXPECT_EQ(source->clock(at_test_time(2.0), 8).kind, ReadingTime::Kind::kNothingNew);
  // A test that ended at the same test time is a sample: it says why the test ended.
  EXPECT_EQ(source->clock(at_test_time(2.0, ChannelStatus::kEndedNormally), 9).kind, ReadingTime::Kind::kSample);
  const SourceEnd end = source->after_last_tick();
  EXPECT_FALSE(end.completed);
  EXPECT_THAT(end.reason, HasSubstr("its own test time is 2.0 s"));
}

TEST(WaveformOnCycler, ATestTimeThatGoesBackOrIsNotANumberIsAClockFault) {
  RunPlan plan = ramp_plan();
  plan.waveform = true;
  const std::unique_ptr<SetPointSource> source = make_set_point_source(plan, nullptr);
  ASSERT_EQ(source->clock(at_test_time(3.0), 0).kind, ReadingTime::Kind::kSample);
  EXPECT_EQ(source->clock(at_test_time(3.0 - 0.5e-6), 1).kind, ReadingTime::Kind::kNothingNew);  // within 1 us
  const ReadingTime back = source->clock(at_test_time(2.9), 2);
  EXPECT_EQ(back.kind, ReadingTime::Kind::kClockFault);
  EXPECT_DOUBLE_EQ(back.time_s, 3.0);  // the last time believed
  EXPECT_THAT(back.reason, HasSubstr("went from 3.00 s to 2.9 s"));
  EXPECT_EQ(source->clock(at_test_time(std::nan("")), 3).kind, ReadingTime::Kind::kClockFault);
}

TEST(WaveformOnCycler, ATestTimeStandingStillForTwoSecondsWhileRunningIsAClockFault) {
  RunPlan plan = ramp_plan();
  plan.waveform = true;
  const std::unique_ptr<SetPointSource> source = make_set_point_source(plan, nullptr);
  ASSERT_EQ(source->clock(at_test_time(1.0), 0).kind, ReadingTime::Kind::kSample);
  for (long k = 1; k < 20; ++k) EXPECT_EQ(source->clock(at_test_time(1.0), k).kind, ReadingTime::Kind::kNothingNew) << k;
  const ReadingTime stuck = source->clock(at_test_time(1.0), 20);
  EXPECT_EQ(stuck.kind, ReadingTime::Kind::kClockFault);
  EXPECT_THAT(stuck.reason, HasSubstr("stood at 1.00 s for 20 readings"));
}

ProcedureStep current_step(double current_a, double duration_s) {
  ProcedureStep s;
  s.name = "hold";
  s.kind = ProcedureStep::Kind::kCurrent;
  s.current_a = current_a;
  s.until = {{StopCondition::Kind::kDuration, duration_s}};
  return s;
}

TEST(ProcedurePlay, ClampsTheSetPointToTheExperimentsLimitsAndEndsWithItsLastStep) {
  RunPlan plan;
  plan.procedure = Procedure{};
  plan.procedure->steps = {current_step(150.0, 1.0), current_step(-5.0, 1.0)};
  ProcedureProgram program(*plan.procedure, plan.packs, 42.5);
  const std::unique_ptr<SetPointSource> source = make_set_point_source(plan, &program);
  EXPECT_FALSE(source->cycler_plays());
  EXPECT_DOUBLE_EQ(source->total_s(), 2.0);
  EXPECT_EQ(source->ticks(), 20 + 2 + 1);  // its bound, a tick per step to end late, and one more
  EXPECT_DOUBLE_EQ(source->next_set_point(0.0), 100.0);  // max_discharge_current_a
  EXPECT_EQ(source->progress_step(), "step 1 'hold'");
  SampleRow s;
  s.time_s = 1.0;
  s.battery_current_a = 100.0;
  source->observe(s, StandReading{});
  EXPECT_TRUE(source->done(1.0).empty());
  EXPECT_DOUBLE_EQ(source->next_set_point(1.0), 0.0);  // no charging: -5 A held at 0
  EXPECT_EQ(source->progress_step(), "step 2 'hold'");
  s.time_s = 2.0;
  source->observe(s, StandReading{});
  EXPECT_EQ(source->done(2.0), "procedure done: 2 step(s) in 2.0 s");
  EXPECT_TRUE(source->progress_step().empty());
  EXPECT_FALSE(source->after_last_tick().completed);
}

TEST(ProcedurePlay, APowerStepDividesByTheLastStringVoltageObserved) {
  RunPlan plan;
  plan.procedure = Procedure{};
  ProcedureStep power;
  power.name = "power";
  power.kind = ProcedureStep::Kind::kPower;
  power.power_w = 400.0;
  power.until = {{StopCondition::Kind::kDuration, 60.0}};
  plan.procedure->steps = {power};
  ProcedureProgram program(*plan.procedure, plan.packs, 50.0);
  const std::unique_ptr<SetPointSource> source = make_set_point_source(plan, &program);
  EXPECT_DOUBLE_EQ(source->next_set_point(0.0), 400.0 / 50.0);  // nothing read yet: the fallback
  SampleRow s;
  s.time_s = 0.1;
  s.string_voltage_v = 40.0;
  source->observe(s, StandReading{});
  EXPECT_DOUBLE_EQ(source->next_set_point(0.1), 10.0);
}

}  // namespace
}  // namespace hilstand
