#pragma once
// A Maccor procedure executed step by step against a cell, in virtual time:
// `hilstand simulate --procedure PROC.000` runs it on a battery model, so a
// procedure is tried before it goes near a tester. Each tick the step's
// control mode sets the current (its limits as clamps: a current step with a
// voltage limit holds that voltage once it reaches it, CC-CV), every end
// entry is checked and the first that holds ends the step and takes its
// goto; Do and Loop count their passes, AdvCycle the cycles, and the report
// entries write data records. What a step cannot be executed from (a
// formula, a waveform) is refused before the first tick.
//
// Currents are hilstand's sign: positive for discharge.

#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "maccor/procedure_file.h"

namespace hilstand::maccor {

// What the procedure runs against. The terminal voltage depends on the state
// only (the model has no feedthrough), so `voltage_after` is what a
// constant-voltage step solves for.
class Cell {
 public:
  virtual ~Cell() = default;
  virtual double voltage() const = 0;
  // The terminal voltage after `dt_s` at `current_a`, leaving the state as it is.
  virtual double voltage_after(double current_a, double dt_s) const = 0;
  virtual void advance(double current_a, double dt_s) = 0;
  virtual double soc() const = 0;
};

struct ExecutionOptions {
  double dt_s = 0.1;  // execute()'s tick; a ProcedureRun is told each tick's
  double capacity_ah = 0;  // the cell's, for C-rates; 0: a C-rate is refused
  // The largest current a constant-voltage step may draw when the step gives
  // no current limit; 0: 2C (needs capacity_ah).
  double max_current_a = 0;
  double max_test_time_s = 30 * 86400.0;  // virtual time; the run stops there, saying so
  std::size_t max_transitions = 10'000'000;  // steps entered, against loops of steps that take no time
  // End entries never checked, as (step, index in its ends): a cycler that
  // misses one, for testing what watches it (shadow.h).
  std::vector<std::pair<int, std::size_t>> ignored_ends;
};

// One step as executed (a step in a loop once per pass).
struct ExecutedStep {
  int step = 0;
  int cycle = 0;
  double start_s = 0, end_s = 0;  // test time
  std::string ended_by;           // the end entry that fired ("voltage <= 3 V"), or why it ended
  int next_step = 0;              // 0: the test ended
  double charge_ah = 0;           // moved in the step, discharge positive
  double energy_wh = 0;
  double end_voltage_v = 0;
  double end_soc = 0;
};

// One data record, as a report entry (or a step's start and end) writes it.
struct RecordRow {
  double test_time_s = 0, step_time_s = 0;
  int step = 0, cycle = 0;
  double current_a = 0, voltage_v = 0;
  double charge_ah = 0, energy_wh = 0;  // since the step began
};

struct Execution {
  std::vector<ExecutedStep> steps;
  std::vector<RecordRow> records;
  double duration_s = 0;
  double final_soc = 0;
  bool reached_end = false;  // an End step ended it (else: `stopped` says why)
  std::string stopped;
  std::vector<int> never_ran;  // steps never entered
  struct EndNeverFired {
    int step = 0;
    std::size_t entry = 0;  // its index in Step::ends
  };
  std::vector<EndNeverFired> ends_never_fired;  // of the steps that ran
};

// What in `p` cannot be executed, one sentence each (a formula step, a
// waveform step, a C-rate with no capacity, a resistance charge); empty: it can.
std::vector<std::string> unsupported(const ProcedureFile& p, const ExecutionOptions& options);

// The procedure a tick at a time, for whoever owns the cell's physics (the
// simulated cycler advances its own string, with the parasitic load across
// it): current() is what the step sets for the next tick, after_tick() takes
// what the tick did, checks the end entries and moves on through the steps
// that take no time. Stepping stops once finished().
class ProcedureRun {
 public:
  // From the cell at `voltage_v`. Throws std::invalid_argument when `unsupported`
  // is not empty. `p` and `options` must outlive the run.
  ProcedureRun(const ProcedureFile& p, const ExecutionOptions& options, double voltage_v);
  ~ProcedureRun();
  ProcedureRun(ProcedureRun&&) noexcept;
  ProcedureRun& operator=(ProcedureRun&&) noexcept;

  // The current for the next tick of `dt_s` (discharge positive), from the
  // cell's predictions (a CC-CV or constant-voltage step solves for it); 0 once finished.
  double current(const Cell& cell, double dt_s) const;
  // The tick of `dt_s` is done: the cell's voltage and SOC after it, and the current that flowed.
  void after_tick(double dt_s, double voltage_v, double current_a, double soc);

  bool finished() const;
  int step() const;   // 1-based, the step in progress (or the last, once finished)
  int cycle() const;
  double test_time_s() const;
  double step_time_s() const;
  // What happened so far; complete once finished() (never_ran and
  // ends_never_fired are filled then).
  const Execution& result() const;

 private:
  class Impl;
  std::unique_ptr<Impl> impl_;
};

// Runs `p` from its first step on `cell` until it ends. Throws
// std::invalid_argument when `unsupported` is not empty.
Execution execute(const ProcedureFile& p, Cell& cell, const ExecutionOptions& options = {});

}  // namespace hilstand::maccor
