#pragma once
// The cross-checks of every reading against physics, the experiment's limits
// and what was commanded (src/runner/README.md, "What is checked"): no I/O and
// no coroutine, so each is tested on hand-made readings.

#include <deque>
#include <string>

#include "common/open_circuit.h"
#include "runner/runner.h"
#include "runner/stand.h"

namespace hilstand {

// Counts one event at time_s in a window of the last `window` seconds; true
// when there are more than `max` in it. O(1) amortised, bounded memory.
bool over_in_window(std::deque<double>& times_s, double time_s, double window_s, int max);

// What a check made of a reading: kOk, or why the run ends there (a typed
// kind for the tests, the reason for the record).
struct ReadingVerdict {
  enum class Kind {
    kOk,
    // ReadingCheck::plausible: the reading is not believed.
    kNotANumber,
    kPackVoltageOutOfRange,
    kStringVoltageOutOfRange,
    kChargeCurrent,
    // ReadingCheck::against_plan.
    kCutoff,  // a pack at the experiment's cut-off: the run ends as planned
    kDischargeCurrent,
    kCurrentBalance,
    kSetPointOutliers,
    kSetPointNotFollowed,
  };
  Kind kind = Kind::kOk;
  std::string reason;
  bool ok() const { return kind == Kind::kOk; }
};

// What the runner last commanded, as a reading is judged against it.
struct Commanded {
  double connected_ohm = kOpenCircuitOhm;  // the resistance last connected (open circuit: all open)
  double setpoint_a = 0;                   // the last set point the cycler took
};

// The checks of one run, holding the counters and the window they need.
class ReadingCheck {
 public:
  // `plan` must outlive the check.
  explicit ReadingCheck(const RunPlan& plan);

  // Every reading against physics and the experiment, before it is used for
  // anything (the first check of a reading).
  ReadingVerdict plausible(const StandReading& r, double time_s) const;
  // A believed reading, after the analysis has seen it: the cut-off, the
  // discharge limit, the current balance against the connected resistance,
  // and the cycler current against the set point it took.
  ReadingVerdict against_plan(const StandReading& r, double time_s, const Commanded& commanded);

  // The relays were switched: the balance's count of misses starts again.
  void relays_switched() { balance_misses_ = 0; }
  // A lost link was re-established: both counts of misses start again.
  void link_restored() { balance_misses_ = setpoint_misses_ = 0; }

 private:
  const RunPlan& plan_;
  double window_s_;
  int balance_misses_ = 0;             // consecutive readings off the current balance
  int setpoint_misses_ = 0;            // consecutive readings off the set point
  std::deque<double> outlier_times_s_;  // readings far off the set point within the window (bounded)
};

}  // namespace hilstand
