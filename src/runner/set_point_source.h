#pragma once
// What a run plays, tick by tick, behind one interface: a current profile
// replayed a set point a tick, a waveform the cycler plays on its own clock,
// a procedure of hilstand's steps (ProcedureProgram), or a Maccor procedure
// the cycler runs on its own, followed step by step beside a shadow of it
// (maccor/shadow.h). Chosen once per run; no I/O here.

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "records/records.h"
#include "runner/procedure_program.h"
#include "runner/runner.h"
#include "runner/stand.h"

namespace hilstand {

// What a reading makes of the run's clock (SetPointSource::clock).
struct ReadingTime {
  enum class Kind {
    kSample,      // a new sample, at time_s
    kNothingNew,  // the cycler's clock did not move: not recorded again
    kClockFault,  // the cycler's clock is not believed: the run ends at time_s for `reason`
  };
  Kind kind = Kind::kSample;
  double time_s = 0;
  // When the cycler plays the profile: the set point in force over the
  // interval the reading closes (the sample's, and what the cycler follows).
  std::optional<double> set_point_a;
  std::string reason;
};

// The loop ran every tick it was given: whether that is the plan's end and why.
struct SourceEnd {
  bool completed = false;
  std::string reason;
};

class SetPointSource {
 public:
  virtual ~SetPointSource() = default;
  SetPointSource(const SetPointSource&) = delete;
  SetPointSource& operator=(const SetPointSource&) = delete;

  double tick_s() const { return tick_s_; }
  // The run's planned length (the progress line's total), and the ticks the loop takes at most.
  double total_s() const { return total_s_; }
  long ticks() const { return ticks_; }
  // The cycler plays the whole profile on its own clock: no set point is sent
  // a tick, and the cycler's test time is the run's.
  virtual bool cycler_plays() const { return false; }

  // The run time at which tick k (0-based) starts.
  virtual double tick_start_s(long k) const { return static_cast<double>(k) * tick_s_; }
  // The set point (A, discharge positive) for the tick starting at run time time_s.
  virtual double next_set_point(double time_s) = 0;
  // The reading that ends tick k: the sample's time, or why it is not one.
  virtual ReadingTime clock(const StandReading& reading, long k);
  // A sample that passed every check, and the reading it came from.
  virtual void observe(const SampleRow& /*sample*/, const StandReading& /*reading*/) {}
  // The plan is over at this sample (a procedure's last step ended): why; empty while it goes on.
  virtual std::string done(double /*time_s*/) const { return {}; }
  // Why the run must stop now, a check of the cycler against the plan having
  // failed (a step that went on past its end); empty while it may go on.
  virtual std::string must_stop() const { return {}; }
  // What happened since the last call, to record: events (a step began, a
  // disagreement with the procedure) and the steps that ended.
  virtual std::vector<EventRow> take_events() { return {}; }
  virtual std::vector<StepRow> take_steps() { return {}; }
  // The step in progress when the run ended at `time_s` for `why`, ended so; nullopt: none.
  virtual std::optional<StepRow> close(double /*time_s*/, const std::string& /*why*/) { return std::nullopt; }
  // The cycler that plays the plan ended its test normally at `time_s`: a
  // completed run, or one cut short (`detail`: the cycler's codes).
  virtual SourceEnd cycler_ended(double time_s, const std::string& detail) const;
  // The progress line's step: "step 3 'pulse (pass 1 of 30)'"; empty for a profile.
  virtual std::string progress_step() const { return {}; }
  // Every tick was taken and the plan did not end on its own.
  virtual SourceEnd after_last_tick() const = 0;

 protected:
  SetPointSource(double tick_s, double total_s, long ticks) : tick_s_(tick_s), total_s_(total_s), ticks_(ticks) {}

 private:
  double tick_s_;
  double total_s_;
  long ticks_;
};

// The source for `plan`: its procedure when it has one (`program`, which
// must then be given and outlive the source), else its profile, played by the
// cycler when plan.waveform. `plan` must outlive the source.
std::unique_ptr<SetPointSource> make_set_point_source(const RunPlan& plan, ProcedureProgram* program);

}  // namespace hilstand
