#pragma once
// What a Maccor procedure (procedure_file.h) does, step by step, and what in
// it the tester would refuse or what could never end: a goto to a step that
// does not exist, a Loop with no Do or no count, a step none of whose end
// entries can fire, a charge with no voltage or time end, a current beyond
// the channel's range. `hilstand validate PROC.000` prints both.

#include <optional>
#include <string>
#include <vector>

#include "maccor/procedure_file.h"

namespace hilstand::maccor {

// What is known of the channel and cell the procedure will run on; each may
// be absent, and then what needs it is not checked (and the check says so).
struct ChannelLimits {
  std::optional<double> max_current_a = {};  // the channel's range
  std::optional<double> capacity_ah = {};    // the cell's, to turn C-rates into amperes
};

enum class ProblemKind {
  kGotoMissingStep,     // an end entry goes to a step the procedure does not have
  kLoopWithoutDo,       // a Loop N with no open Do N before it
  kDoWithoutLoop,       // a Do N never closed by a Loop N
  kLoopWithoutCount,    // a Loop with no Loop Cnt end entry: it would never exit
  kCannotEnd,           // a step none of whose end entries can fire
  kChargeWithoutVoltageOrTimeEnd,
  kCurrentBeyondRange,  // a set current or limit above the channel's range
  kNoEndStep,           // no End step: the test has no end the tester knows
};

struct ProcedureProblem {
  ProblemKind kind = ProblemKind::kCannotEnd;
  int step = 0;  // 1-based; 0 for the whole procedure
  int line = 0;
  std::string message;  // a sentence, naming the step and what would fix it
};

std::vector<ProcedureProblem> check_procedure(const ProcedureFile& p, const ChannelLimits& limits = {});

// "charge at 2C, then 4.2 V (CC-CV)", "rest", "loop 1: back to step 6, 30 passes": what the step does.
std::string describe_action(const Step& s);
// "voltage >= 4.25 V (channel safety)", "step time = 15 min": what an end entry waits for.
std::string describe_end(const EndEntry& e);

// The steps as a numbered table, one line per end entry: what each step does,
// what ends it and where it goes, and its reports; then a line for each problem.
std::string steps_table(const ProcedureFile& p, const std::vector<ProcedureProblem>& problems);

// A current as the procedure writes it, in amperes: as is, or a C-rate times
// the capacity; nullopt for a C-rate with no capacity known.
std::optional<double> amperes(const Amount& a, const ChannelLimits& limits);

}  // namespace hilstand::maccor
