// The three set-point sources (set_point_source.h): a profile replayed in
// direct mode, a waveform on the cycler's clock, a procedure.
#include "runner/set_point_source.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>

namespace hilstand {
namespace {

// A waveform run waits this long past the waveform's length for the cycler to end it.
constexpr double kWaveformEndGraceS = 5.0;
// The cycler's test time may stand still this long while it reports the test running.
constexpr double kTestClockStallS = 2.0;

double tick_s_of(const RunPlan& plan) { return std::chrono::duration<double>(plan.tick).count(); }

// The profile replayed a set point a tick, from its start.
class ProfileReplay : public SetPointSource {
 public:
  explicit ProfileReplay(const RunPlan& plan)
      : SetPointSource(tick_s_of(plan), plan.profile.end_s() - plan.profile.start_s(),
                       std::lround((plan.profile.end_s() - plan.profile.start_s()) / tick_s_of(plan))),
        plan_(plan),
        t0_(plan.profile.start_s()) {}

  double next_set_point(double time_s) override { return plan_.profile.value_at(t0_ + time_s); }
  SourceEnd after_last_tick() const override { return {true, fmt::format("profile done ({:.1f} s)", total_s())}; }

 private:
  const RunPlan& plan_;
  double t0_;
};

// The profile handed to the cycler whole (Cycler::start_waveform), played on
// its clock: the cycler's test time is the run's.
class WaveformOnCycler : public SetPointSource {
 public:
  // A waveform ends on the cycler's clock, which may run behind ours: a grace to see it end.
  explicit WaveformOnCycler(const RunPlan& plan)
      : SetPointSource(tick_s_of(plan), plan.profile.end_s() - plan.profile.start_s(),
                       std::lround((plan.profile.end_s() - plan.profile.start_s() + kWaveformEndGraceS) /
                                   tick_s_of(plan))),
        plan_(plan),
        t0_(plan.profile.start_s()) {}

  bool cycler_plays() const override { return true; }
  double tick_start_s(long /*k*/) const override { return test_time_s_; }
  double next_set_point(double time_s) override { return plan_.profile.value_at(t0_ + time_s); }

  ReadingTime clock(const StandReading& reading, long /*k*/) override {
    const double tick_s = this->tick_s();
    // The cycler's clock is the run's: believed only while it moves forward.
    if (!std::isfinite(reading.test_time_s) || reading.test_time_s + 1e-6 < test_time_s_) {
      return {ReadingTime::Kind::kClockFault, test_time_s_, std::nullopt,
              fmt::format("the cycler's test time went from {:.2f} s to {} s: the test playing "
                          "is not the one started (reset or restarted on the tester?)",
                          test_time_s_, reading.test_time_s)};
    }
    const bool moved = reading.test_time_s > test_time_s_ + 1e-9;
    stalled_ticks_ = moved || reading.status != ChannelStatus::kRunning ? 0 : stalled_ticks_ + 1;
    if (static_cast<double>(stalled_ticks_) * tick_s >= kTestClockStallS) {
      return {ReadingTime::Kind::kClockFault, test_time_s_, std::nullopt,
              fmt::format("the cycler's test time stood at {:.2f} s for {} readings while the "
                          "channel reported its test running: its clock or its replies are stuck",
                          test_time_s_, stalled_ticks_)};
    }
    // A reading at the same test time as the last carries nothing new (and a
    // zero time step is nothing to estimate over): not recorded again.
    if (!moved && reading.status == ChannelStatus::kRunning) return {ReadingTime::Kind::kNothingNew, test_time_s_, {}, {}};
    test_time_s_ = reading.test_time_s;
    // The row in force over the interval the reading closes (half a tick back).
    const double set_point_a = plan_.profile.value_at(t0_ + std::max(0.0, test_time_s_ - 0.5 * tick_s));
    return {ReadingTime::Kind::kSample, test_time_s_, set_point_a, {}};
  }

  SourceEnd after_last_tick() const override {
    return {false, fmt::format("the cycler had not ended the {:.1f} s waveform within {:.1f} s of the "
                               "controller's clock (its own test time is {:.1f} s): its clock runs slow, or the "
                               "test is stuck",
                               total_s(), total_s() + kWaveformEndGraceS, test_time_s_)};
  }

 private:
  const RunPlan& plan_;
  double t0_;
  double test_time_s_ = 0;  // a waveform run's clock: the cycler's test time at the last reading
  int stalled_ticks_ = 0;   // readings in a row in which that clock did not move
};

// A procedure's steps (ProcedureProgram), a set point a tick.
class ProcedurePlay : public SetPointSource {
 public:
  // A procedure ends with its last step; its bound (every step has one) only
  // sizes the loop and the progress line.
  // (Each step ends on the first reading at or past its condition, up to a tick late.)
  ProcedurePlay(const RunPlan& plan, ProcedureProgram& program)
      : SetPointSource(tick_s_of(plan), program.bound_s(),
                       static_cast<long>(std::ceil(program.bound_s() / tick_s_of(plan)) + plan.procedure->steps.size()) +
                           1),
        plan_(plan),
        program_(program) {}

  double next_set_point(double time_s) override {
    // The procedure's set point, never beyond the experiment's limits (a power
    // step's current grows as the voltage falls).
    return std::clamp(program_.setpoint_a(time_s, last_string_v_), -plan_.limits.max_charge_current_a,
                      plan_.limits.max_discharge_current_a);
  }
  void observe(const SampleRow& sample) override {
    last_string_v_ = sample.string_voltage_v;
    program_.observe(sample);
  }
  std::string done(double time_s) const override {
    if (!program_.done()) return {};
    return fmt::format("procedure done: {} step(s) in {:.1f} s", program_.steps_played(), time_s);
  }
  std::string progress_step() const override {
    std::string step;
    if (program_.current()) step = fmt::format("step {} '{}'", program_.steps_played(), program_.current()->name);
    return step;
  }
  SourceEnd after_last_tick() const override {
    // Cannot happen while every step is bounded; said plainly if it does.
    return {false, fmt::format("the procedure did not end within its bound of {:.1f} s", total_s())};
  }

 private:
  const RunPlan& plan_;
  ProcedureProgram& program_;
  double last_string_v_ = std::numeric_limits<double>::quiet_NaN();  // the last believed reading's
};

}  // namespace

ReadingTime SetPointSource::clock(const StandReading& /*reading*/, long k) {
  return {ReadingTime::Kind::kSample, static_cast<double>(k + 1) * tick_s_, std::nullopt, {}};
}

std::unique_ptr<SetPointSource> make_set_point_source(const RunPlan& plan, ProcedureProgram* program) {
  if (plan.procedure) return std::make_unique<ProcedurePlay>(plan, *program);
  if (plan.waveform) return std::make_unique<WaveformOnCycler>(plan);
  return std::make_unique<ProfileReplay>(plan);
}

}  // namespace hilstand
