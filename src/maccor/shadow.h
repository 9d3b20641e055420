#pragma once
// A shadow of a Maccor procedure beside the cycler that runs it: fed the
// cycler's readings in order (its step, times and measurements), it checks
// each step change against the procedure. The end entry that ended the step
// must be one that could have fired on the readings seen (within the sensors'
// tolerances and the time between two readings), and the step the cycler went
// to must be the one that entry's goto leads to (through the Do, Loop and
// AdvCycle steps, whose passes the shadow counts as the tester does). A step
// that goes on although one of its ends holds clearly, on two readings in a
// row, is a disagreement too: the one a controller stops a run for (a step
// that went on past its voltage end).

#include <optional>
#include <string>
#include <vector>

#include "maccor/procedure_file.h"

namespace hilstand::maccor {

// One reading of the cycler running the procedure.
struct CyclerReading {
  double test_time_s = 0;
  double step_time_s = 0;
  int step = 0;  // 1-based, as the procedure numbers them
  double voltage_v = 0;
  double current_a = 0;    // discharge positive
  double capacity_ah = 0;  // moved in the step, as the tester counts it (magnitude)
};

struct ShadowOptions {
  double capacity_ah = 0;        // the cell's, for C-rates; 0: ends in C-rates are taken as always possible
  double voltage_tolerance_v = 0.02;
  double current_tolerance_a = 0.02;
  double time_tolerance_s = 0.5;  // beyond the time between the readings either side of a change
};

enum class DisagreementKind {
  kNoEndCouldHaveFired,  // the step changed, but none of its end entries could have fired
  kWrongNextStep,        // an end could have fired, but no such end's goto leads where the cycler went
  kOverranEnd,           // the step went on although one of its ends held clearly, twice in a row
};
std::string_view to_string(DisagreementKind k);  // "no_end_could_have_fired", "wrong_next_step", "overran_end"

struct Disagreement {
  DisagreementKind kind = DisagreementKind::kNoEndCouldHaveFired;
  double test_time_s = 0;
  int step = 0;       // the step the cycler was in
  int next_step = 0;  // where it went (0: it stayed, kOverranEnd)
  std::string message;
};

class ProcedureShadow {
 public:
  // `p` must outlive the shadow.
  ProcedureShadow(const ProcedureFile& p, ShadowOptions options);

  // The next reading (in time order); the disagreements it shows.
  std::vector<Disagreement> observe(const CyclerReading& r);
  // The step the shadow expects the cycler to be in.
  int expected_step() const { return step_; }
  // The end entry that ended the last step change as the procedure says
  // ("voltage <= 3 V"); empty when no end could have fired there.
  const std::string& last_step_end() const { return last_step_end_; }

 private:
  // The first step that takes time from `n`, through Do/Loop/AdvCycle with
  // `passes` (changed as the tester would); 0 for an End or a step the procedure lacks.
  int timed_step_from(int n, std::vector<int>& passes) const;
  bool could_have_fired(const EndEntry& e, const CyclerReading& last, double gap_s) const;
  bool holds_clearly(const EndEntry& e, const CyclerReading& r) const;
  double amps(const Amount& a) const;

  const ProcedureFile& p_;
  ShadowOptions o_;
  std::vector<int> passes_;  // per loop level 1..3, index 0 unused
  int step_ = 0;
  std::optional<CyclerReading> last_;  // the last reading in step_
  int overrun_readings_ = 0;           // readings in a row on which an end held clearly
  bool overrun_reported_ = false;
  std::string last_step_end_;
};

}  // namespace hilstand::maccor
