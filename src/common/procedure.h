#pragma once
// Procedure experiments: a sequence of steps (rest, constant current, constant
// power, a pulse train, a replayed profile), each ending on its own stop
// conditions, grouped in loops. The experiment file's [[procedure.step]]
// tables are read into this (src/experiments); the runner plays it
// (src/runner/procedure_program.h). Loops are unrolled when the file is read,
// so the runner walks a flat list of steps; a loop's own stop conditions end
// the loop wherever it is. Values in SI units, currents positive for discharge.

#include <cstddef>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace hilstand {

// What ends a step or a loop: the first condition met, checked on every sample.
struct StopCondition {
  enum class Kind {
    kDuration,            // time since the step (or loop) began, s
    kPackVoltageBelow,    // any pack at or below, V
    kPackVoltageAbove,    // any pack at or above, V
    kStringVoltageBelow,  // the string at or below, V
    kStringVoltageAbove,  // the string at or above, V
    kCharge,              // charge passed since the step (or loop) began, either sign, C
  };
  Kind kind = Kind::kDuration;
  double value = 0;
};
// "duration 30 s", "pack voltage <= 17.2 V", "charge 1.5 Ah": for messages and the steps table.
std::string describe(const StopCondition& c);

struct ProcedureStep {
  enum class Kind { kRest, kCurrent, kPower, kPulses, kProfile };
  std::string name;  // as written, with the loop pass when unrolled: "pulse (pass 3 of 10)"
  Kind kind = Kind::kRest;
  double current_a = 0;  // kCurrent
  double power_w = 0;    // kPower: the string's, discharge positive
  // kPulses: `count` periods of high_a for high_s, then low_a for low_s.
  double high_a = 0, low_a = 0, high_s = 0, low_s = 0;
  int count = 0;
  // kProfile: current set points from the step's start, held until the next
  // (zero-order hold); the step ends at the last sample's time.
  std::string profile_path;
  std::vector<double> profile_time_s;  // from 0
  std::vector<double> profile_current_a;
  std::vector<StopCondition> until;  // any one ends the step
  std::vector<std::size_t> loops;    // the loops (Procedure::loops) this step is in, outermost first
  std::size_t source_line = 0;       // its [[procedure.step]] table in the experiment file
};
// "rest", "current", "power", "pulses", "profile": the text an experiment's
// [[procedure.step]] kind and the steps table (steps.kind) hold.
std::string_view to_string(ProcedureStep::Kind k);
std::optional<ProcedureStep::Kind> parse_step_kind(std::string_view text);  // nullopt for any other text
std::span<const ProcedureStep::Kind> all_step_kinds();

// One pass through a loop's steps, or all of its passes: a loop's stop
// conditions count from its first pass and end it after the step in progress.
struct ProcedureLoop {
  std::string name;
  int repeat = 1;
  std::vector<StopCondition> until;
  std::size_t first_step = 0;  // the loop's steps in Procedure::steps: [first_step, end_step)
  std::size_t end_step = 0;
};

struct Procedure {
  std::vector<ProcedureStep> steps;  // unrolled, in order
  std::vector<ProcedureLoop> loops;
};

// The longest a step can last: its duration condition or its own length
// (pulses, profile), whichever is shorter. Every step has one (the experiment
// reader insists), so a procedure always ends.
double step_bound_s(const ProcedureStep& s);
// The sum over every step: the longest the procedure can take.
double procedure_bound_s(const Procedure& p);

}  // namespace hilstand
