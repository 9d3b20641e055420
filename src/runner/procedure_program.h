#pragma once
// Plays a procedure (common/procedure.h) sample by sample for the runner: the
// set point of each tick from the step in progress, and after every believed
// reading the stop conditions of the step and of the loops around it. The
// runner's safety limits stay in force above it; this decides only when a
// step is over. Deterministic and free of I/O, so it is tested on its own.

#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include "common/procedure.h"
#include "records/records.h"

namespace hilstand {

class ProcedureProgram {
 public:
  // packs: how many pack voltages a sample carries. fallback_string_v: the
  // string voltage a power step divides by before anything was read (the
  // highest the string may have, so the first current is the smallest).
  ProcedureProgram(const Procedure& procedure, std::size_t packs, double fallback_string_v);

  // The set point (A, discharge positive) for the tick starting at run time
  // time_s. string_voltage_v: the last reading's, NaN before the first.
  double setpoint_a(double time_s, double string_voltage_v) const;

  // A believed reading: counts the charge, ends the step (or the loop) whose
  // condition it meets and begins the next one at the reading's time.
  void observe(const SampleRow& s);

  bool done() const { return index_ >= procedure_.steps.size(); }
  const ProcedureStep* current() const { return done() ? nullptr : &procedure_.steps[index_]; }
  // Steps that ended since the last call, and the 0-based indexes of the
  // steps that began (the first one at time 0 included).
  std::vector<StepRow> take_ended();
  std::vector<std::size_t> take_begun();
  // The run ended (cut-off, stop, failure) at time_s with a step in progress:
  // its row, ended for `why`. Nothing when the procedure had finished.
  std::optional<StepRow> close(double time_s, const std::string& why);

  int steps_played() const { return played_; }
  double bound_s() const { return procedure_bound_s(procedure_); }

 private:
  void begin(std::size_t index, double time_s);
  void end(double time_s, std::string reason, std::size_t next);
  StepRow row(double ended_s, std::string reason) const;  // the step in progress, ended
  // The reason the step or a loop around it is over at this reading, and
  // where to go next; nullopt while it goes on.
  struct Ending {
    std::string reason;
    std::size_t next;
  };
  std::optional<Ending> ending(const SampleRow& s) const;
  bool met(const StopCondition& c, const SampleRow& s, double elapsed_s, double charge_c) const;

  const Procedure& procedure_;
  std::size_t packs_;
  double fallback_string_v_;
  std::size_t index_ = 0;
  double step_start_s_ = 0;
  double step_charge_c_ = 0;
  double last_time_s_ = 0;
  int played_ = 0;
  std::vector<bool> loop_entered_;
  std::vector<double> loop_start_s_;
  std::vector<double> loop_charge_c_;
  std::vector<StepRow> ended_;
  std::vector<std::size_t> begun_;
};

}  // namespace hilstand
