// The four set-point sources (set_point_source.h): a profile replayed in
// direct mode, a waveform on the cycler's clock, a procedure of hilstand's
// steps, a Maccor procedure the cycler runs.
#include "runner/set_point_source.h"

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <utility>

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

// The cycler's test time as the run's clock, believed only while it moves
// forward and moves at all while the cycler says the test runs.
class CyclerClock {
 public:
  // The reading's time as a sample, or why it is none (no set point in it).
  ReadingTime follow(const StandReading& reading, double tick_s) {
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
    return {ReadingTime::Kind::kSample, test_time_s_, std::nullopt, {}};
  }
  double now_s() const { return test_time_s_; }  // the test time at the last reading

 private:
  double test_time_s_ = 0;
  int stalled_ticks_ = 0;  // readings in a row in which the clock did not move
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
  double tick_start_s(long /*k*/) const override { return clock_.now_s(); }
  double next_set_point(double time_s) override { return plan_.profile.value_at(t0_ + time_s); }

  ReadingTime clock(const StandReading& reading, long /*k*/) override {
    ReadingTime at = clock_.follow(reading, tick_s());
    // The row in force over the interval the reading closes (half a tick back).
    if (at.kind == ReadingTime::Kind::kSample) {
      at.set_point_a = plan_.profile.value_at(t0_ + std::max(0.0, at.time_s - 0.5 * tick_s()));
    }
    return at;
  }

  SourceEnd cycler_ended(double time_s, const std::string& detail) const override {
    if (time_s >= total_s() - tick_s() - 1e-6) {
      return {true, fmt::format("waveform played to its end ({:.1f} s on the cycler's clock)", time_s)};
    }
    return {false, fmt::format("the cycler ended the waveform at {:.1f} s of {:.1f} s ({})", time_s, total_s(), detail)};
  }

  SourceEnd after_last_tick() const override {
    return {false, fmt::format("the cycler had not ended the {:.1f} s waveform within {:.1f} s of the "
                               "controller's clock (its own test time is {:.1f} s): its clock runs slow, or the "
                               "test is stuck",
                               total_s(), total_s() + kWaveformEndGraceS, clock_.now_s())};
  }

 private:
  const RunPlan& plan_;
  double t0_;
  CyclerClock clock_;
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
  void observe(const SampleRow& sample, const StandReading& /*reading*/) override {
    last_string_v_ = sample.string_voltage_v;
    last_time_s_ = sample.time_s;
    program_.observe(sample);
  }
  std::vector<EventRow> take_events() override {
    std::vector<EventRow> events;
    for (std::size_t index : program_.take_begun()) {
      const ProcedureStep& st = plan_.procedure->steps[index];
      std::string until;
      for (const auto& c : st.until) until += (until.empty() ? " until " : " or ") + describe(c);
      // It began at the last reading (0 for the first).
      events.push_back({last_time_s_, EventKind::kStep,
                        fmt::format("step {} '{}' ({}){}", program_.steps_played(), st.name, to_string(st.kind), until)});
    }
    return events;
  }
  std::vector<StepRow> take_steps() override { return program_.take_ended(); }
  std::optional<StepRow> close(double time_s, const std::string& why) override { return program_.close(time_s, why); }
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
  double last_time_s_ = 0;
};

// A Maccor procedure the cycler runs on its own (Cycler::start_procedure),
// followed on its clock: each reading's step, cycle and step time go to a
// shadow of the procedure, whose disagreements are events (and, for the
// kinds the plan names, a stop); each step change ends a step row.
class ProcedureOnCycler : public SetPointSource {
 public:
  explicit ProcedureOnCycler(const RunPlan& plan)
      : SetPointSource(tick_s_of(plan), plan.cycler_procedure->expected_s,
                       std::lround(plan.cycler_procedure->bound_s / tick_s_of(plan))),
        procedure_(*plan.cycler_procedure),
        shadow_(*procedure_.file, procedure_.shadow) {}

  bool cycler_plays() const override { return true; }
  double tick_start_s(long /*k*/) const override { return clock_.now_s(); }
  // No set point is sent: the cycler's own current is the step's.
  double next_set_point(double /*time_s*/) override { return last_current_a_; }

  ReadingTime clock(const StandReading& reading, long /*k*/) override {
    ReadingTime at = clock_.follow(reading, tick_s());
    if (at.kind == ReadingTime::Kind::kSample) at.set_point_a = reading.cycler_current_a;
    return at;
  }

  void observe(const SampleRow& sample, const StandReading& reading) override {
    last_current_a_ = reading.cycler_current_a;
    if (!reading.cycler_step) {
      if (stop_.empty()) {
        stop_ = "the cycler's readings do not say which step of the procedure it is in, so the run cannot follow it";
      }
      return;
    }
    const CyclerStep& at = *reading.cycler_step;
    const maccor::CyclerReading r{.test_time_s = sample.time_s,
                                  .step_time_s = at.step_time_s,
                                  .step = at.step,
                                  .voltage_v = reading.string_voltage_v,
                                  .current_a = reading.cycler_current_a,
                                  .capacity_ah = at.capacity_ah};
    for (const maccor::Disagreement& d : shadow_.observe(r)) {
      events_.push_back({d.test_time_s, EventKind::kDisagreement, fmt::format("{}: {}", to_string(d.kind), d.message)});
      const bool stops = std::find(procedure_.stop_on.begin(), procedure_.stop_on.end(), d.kind) !=
                         procedure_.stop_on.end();
      if (stops && stop_.empty()) {
        stop_ = fmt::format("the cycler disagrees with the procedure ({}): {}", to_string(d.kind), d.message);
      }
    }
    if (at.step != step_) {
      if (step_ != 0) {
        const std::string ended = shadow_.last_step_end().empty()
                                      ? fmt::format("the cycler went to step {}", at.step)
                                      : fmt::format("{} (to step {})", shadow_.last_step_end(), at.step);
        // Ended at the reading that shows the change, where the next step begins.
        ended_.push_back(row(sample.time_s, ended));
      }
      step_ = at.step;
      step_started_s_ = last_ ? sample.time_s : 0.0;
      ++steps_begun_;
      events_.push_back({step_started_s_, EventKind::kStep,
                         fmt::format("step {} of the procedure ({}), cycle {}", step_, describe_step(), at.cycle)});
    }
    last_ = Last{sample.time_s, at.capacity_ah};
  }

  std::string must_stop() const override { return stop_; }
  std::vector<EventRow> take_events() override { return std::exchange(events_, {}); }
  std::vector<StepRow> take_steps() override { return std::exchange(ended_, {}); }
  std::optional<StepRow> close(double time_s, const std::string& why) override {
    if (step_ == 0) return std::nullopt;
    StepRow r = row(std::max(time_s, last_ ? last_->time_s : 0.0), "run ended: " + why);
    step_ = 0;
    return r;
  }
  std::string progress_step() const override {
    return step_ == 0 ? std::string() : fmt::format("step {} ({})", step_, describe_step());
  }
  SourceEnd cycler_ended(double time_s, const std::string& /*detail*/) const override {
    return {true, fmt::format("procedure {} ran to its End on the cycler ({} step(s) in {:.1f} s on its clock)",
                              procedure_.delivery.name, steps_begun_, time_s)};
  }
  SourceEnd after_last_tick() const override {
    return {false, fmt::format("the cycler had not ended procedure {} within {:.1f} s (the dry run on the battery "
                               "model took {:.1f} s; its test time is {:.1f} s): a step that does not end, or a "
                               "battery far from its model",
                               procedure_.delivery.name, procedure_.bound_s, procedure_.expected_s, clock_.now_s())};
  }

 private:
  struct Last {
    double time_s = 0;
    double capacity_ah = 0;
  };
  const maccor::Step* current() const {
    const auto& steps = procedure_.file->steps;
    return step_ >= 1 && step_ <= static_cast<int>(steps.size()) ? &steps[static_cast<std::size_t>(step_ - 1)]
                                                                  : nullptr;
  }
  std::string describe_step() const {
    const maccor::Step* s = current();
    if (!s) return "not in the procedure";
    return s->mode == maccor::StepMode::kNone ? std::string(to_string(s->type))
                                              : fmt::format("{} {}", to_string(s->type), to_string(s->mode));
  }
  // The step in progress as a steps row, ended at `ended_s` by `why`.
  StepRow row(double ended_s, std::string why) const {
    const maccor::Step* s = current();
    StepRow r;
    r.index = steps_begun_;
    r.name = fmt::format("step {} {}", step_, describe_step());
    r.kind = ProcedureStep::Kind::kRest;
    double sign = 0;
    if (s && (s->type == maccor::StepType::kDischarge || s->type == maccor::StepType::kDischargeFunction)) sign = 1;
    if (s && (s->type == maccor::StepType::kCharge || s->type == maccor::StepType::kChargeFunction)) sign = -1;
    if (sign != 0) r.kind = s->mode == maccor::StepMode::kPower ? ProcedureStep::Kind::kPower : ProcedureStep::Kind::kCurrent;
    if (s && s->type == maccor::StepType::kFastWave) r.kind = ProcedureStep::Kind::kProfile;
    r.started_s = step_started_s_;
    r.ended_s = ended_s;
    r.end_reason = std::move(why);
    r.charge_c = sign * (last_ ? last_->capacity_ah : 0.0) * 3600.0;
    return r;
  }

  const CyclerProcedure& procedure_;
  maccor::ProcedureShadow shadow_;
  CyclerClock clock_;
  double last_current_a_ = 0;
  int step_ = 0;            // the cycler's step at the last reading; 0 before the first
  int steps_begun_ = 0;     // steps entered so far (a step in a loop once per pass)
  double step_started_s_ = 0;
  std::optional<Last> last_;  // the last reading's time and the step's capacity then
  std::vector<EventRow> events_;
  std::vector<StepRow> ended_;
  std::string stop_;
};

}  // namespace

ReadingTime SetPointSource::clock(const StandReading& /*reading*/, long k) {
  return {ReadingTime::Kind::kSample, static_cast<double>(k + 1) * tick_s_, std::nullopt, {}};
}

SourceEnd SetPointSource::cycler_ended(double time_s, const std::string& detail) const {
  return {false, fmt::format("the cycler ended the test at {:.1f} s ({})", time_s, detail)};
}

std::unique_ptr<SetPointSource> make_set_point_source(const RunPlan& plan, ProcedureProgram* program) {
  if (plan.procedure) return std::make_unique<ProcedurePlay>(plan, *program);
  if (plan.cycler_procedure) return std::make_unique<ProcedureOnCycler>(plan);
  if (plan.waveform) return std::make_unique<WaveformOnCycler>(plan);
  return std::make_unique<ProfileReplay>(plan);
}

}  // namespace hilstand
