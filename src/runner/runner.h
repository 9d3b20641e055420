#pragma once
// The live runner: replays a current profile on a stand at 10 Hz, switches the
// parasitic load on schedule, watches the software limits, feeds the live
// analysis every sample and records everything. Every way out goes through
// RunState::kStopping, which switches the output off and opens the relays.

#include <atomic>
#include <chrono>
#include <coroutine>
#include <deque>
#include <exception>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/open_circuit.h"
#include "common/procedure.h"
#include "common/safety_limits.h"
#include "maccor/procedure_file.h"
#include "maccor/shadow.h"
#include "model/load_profile.h"
#include "runner/procedure_program.h"
#include "records/records.h"
#include "runner/run_state.h"
#include "runner/stand.h"
#include "runner/task.h"

namespace hilstand {

struct ParasiticStep {
  double at_s = 0;
  double resistance_ohm = 0;
  std::optional<double> until_s;
};

// How far a reading may stray before the stand is disbelieved (the
// stand is cross-checked, not believed). One place for every threshold; the
// defaults and why they are what they are: src/runner/README.md.
struct PlausibilitySettings {
  // Current balance: the residual i* - i_m* (battery minus cycler current) must
  // be what the connected resistance implies, V / R, or 0 when all is open,
  // within tolerance_a + tolerance_fraction * V / R, else `debounce_samples` in
  // a row are a relay that did not do what it was told (or someone else's).
  double balance_tolerance_a = 1.7;
  double balance_tolerance_fraction = 0.05;
  int balance_debounce_samples = 8;
  // The cycler's current must follow the set point it accepted: off by more
  // than the tolerance for `setpoint_debounce_samples` in a row, or by more
  // than `setpoint_outlier_factor` times it more than `max_setpoint_outliers`
  // times within `window` (someone else's set points slipping in between ours).
  double setpoint_tolerance_a = 1.7;
  double setpoint_tolerance_fraction = 0.02;
  int setpoint_debounce_samples = 10;
  double setpoint_outlier_factor = 3.0;
  int max_setpoint_outliers = 5;
  // A charge current (negative) beyond the experiment's max_charge_current_a by this much.
  double charge_tolerance_a = 0.5;
  // Throttle rejections (Result 3), and ticks started more than `late_tick`
  // late (real time), allowed within any `window`.
  int max_throttle_rejections = 10;
  int max_late_ticks = 10;
  std::chrono::milliseconds late_tick{100};
  std::chrono::milliseconds window{10000};
  // The stop: after output off and relays open, the mean residual of this many
  // readings (after one to settle) must be within balance_tolerance_a.
  int stop_verify_samples = 8;
};

// A Maccor procedure the cycler runs on its own ([profile] procedure): the
// run follows the cycler's step, cycle and test time, and checks each step
// change against a shadow of the procedure (maccor/shadow.h).
struct CyclerProcedure {
  std::shared_ptr<const maccor::ProcedureFile> file;  // as read and checked
  ProcedureDelivery delivery;
  // The dry run's length on the experiment's battery model: the progress
  // line's total. The run waits up to bound_s for the cycler to end the test.
  double expected_s = 0;
  double bound_s = 0;
  maccor::ShadowOptions shadow;
  // The disagreements that stop the run safely; the others are events.
  std::vector<maccor::DisagreementKind> stop_on = {maccor::DisagreementKind::kOverranEnd};
};

struct RunPlan {
  LoadProfile profile;  // current set points, replayed from profile.start_s()
  // When set, the run plays this instead of the profile: steps with stop
  // conditions (procedure_program.h); it ends when its last step ends.
  std::optional<Procedure> procedure;
  // The profile handed to the cycler whole, played on its clock (Cycler::
  // start_waveform), instead of a set point a tick: readings, the prognoser
  // and the parasitic schedule then follow the cycler's test time.
  bool waveform = false;
  // When set, the cycler runs this procedure instead of the profile.
  std::optional<CyclerProcedure> cycler_procedure;
  std::vector<ParasiticStep> parasitic;
  SafetyLimits limits;  // per pack, from the experiment
  PlausibilitySettings plausibility;
  std::size_t packs = 2;
  int max_reconnects = 0;  // 0: a lost link aborts the run
  std::chrono::milliseconds tick{100};
};

// The profile of a waveform plan as the cycler is to play it: one sample a
// tick from the profile's start, and the ends and limits the runner programs.
WaveformPlay waveform_play(const RunPlan& plan);

struct RunResult {
  RunState state = RunState::kIdle;
  RunOutcome outcome = RunOutcome::kFailed;  // a cut-off is a completed run (ended as planned)
  EndKind end_kind = EndKind::kError;        // why, as a kind; `reason` says it in words
  bool reached_cutoff = false;
  // The stop could not make the stand safe (outcome kUnsafeStop): a resistor
  // is still across the string, or the relays could neither be opened nor
  // shown open. The reason says what was measured.
  bool left_unsafe = false;
  std::string reason;
  long ticks = 0;
  int throttle_rejections = 0;
  int reconnects = 0;
  bool data_complete = false;  // every row reached the recorder and was flushed
  std::vector<double> tick_lateness_ms;  // real-time mode only
  std::string cycler_serial;  // the system id the cycler gave when the stand was prepared; empty before
};

// Where the rows go (the SQLite store in production).
class RunRecorder {
 public:
  virtual ~RunRecorder() = default;
  virtual void sample(const SampleRow& s) = 0;  // may be buffered
  virtual void estimate(const EstimateRow& e) = 0;
  virtual void parasitic(const ParasiticRow& p) = 0;
  virtual void prediction(const PredictionRow& p) = 0;
  virtual void event(const EventRow& e) = 0;  // committed at once
  virtual void step(const StepRow& s) = 0;    // a procedure step that ended; committed at once
  virtual void flush() = 0;                   // commits what is buffered
  // The reading taken after the stop (output off, relays open): the record's
  // last sample, stored as any other.
  virtual void final_sample(const SampleRow& s) { sample(s); }
};

// The live prognoser as the runner sees it: fed every sample, it returns what
// to record. In real time it must return quickly (predictions run elsewhere).
struct AnalysisOutput {
  std::vector<EstimateRow> estimates;
  std::optional<ParasiticRow> parasitic;
  std::vector<PredictionRow> predictions;
  std::vector<EventRow> events;  // e.g. a detection
};
class LiveAnalysis {
 public:
  virtual ~LiveAnalysis() = default;
  virtual AnalysisOutput on_sample(const SampleRow& s) = 0;
  // Called once when the loop ends: waits for predictions still running.
  virtual AnalysisOutput finish() = 0;
  virtual std::string status_line() const = 0;  // latest SOC and verdict, for progress
  // Predictions that fell due while the last was still being made, and were
  // skipped (real time: the loop never waits for one).
  virtual int predictions_skipped() const { return 0; }
  // A prediction is still being made elsewhere (real time): finish() would
  // wait for it. The runner waits tick by tick instead, so that in a loop of
  // many runs the others go on meanwhile.
  virtual bool predicting() const { return false; }
};

struct Progress {
  double time_s = 0;
  double total_s = 0;
  std::vector<double> pack_voltage_v;
  std::string analysis;  // LiveAnalysis::status_line()
  std::string step;      // a procedure's step in progress: "step 3 'pulse (pass 1 of 30)'"; empty for a profile
};

// One of a run's per-tick device calls (a set point, a reading, the wait for
// the next tick), as the runner's loop awaits it. A TickIo carries it out:
// DirectTickIo at once on the run's own devices (Runner::run), the
// orchestrator batched with every other run's calls (orchestrator.h).
struct TickCall {
  enum class Kind { kSetCurrent, kRead, kTick };
  Kind kind = Kind::kRead;
  Cycler* cycler = nullptr;  // kSetCurrent, kRead
  double current_a = 0;      // kSetCurrent
  long tick = 0;             // kTick: the run's own tick number, 1 for the first wait
  // What came back; `error` (a DeviceError, usually) is rethrown in the run.
  SetPointResult set_result = SetPointResult::kOk;
  StandReading reading;
  std::chrono::nanoseconds lateness{0};
  std::exception_ptr error;
  std::coroutine_handle<> waiting;  // resumed by the TickIo when it queued the call
};

// Carries out one kSetCurrent or kRead on the call's own cycler, any error
// kept in the call: what every TickIo does for a cycler without a link.
void carry_directly(TickCall& call);

// Several channels' calls over the one link they share (a MacNet connection
// to one cycler): carried out together, each call's result or error in it.
class TickLink {
 public:
  virtual ~TickLink() = default;
  // Every call is kSetCurrent or kRead on a cycler whose tick_link() is this.
  virtual void carry(const std::vector<TickCall*>& calls) = 0;
};

class TickIo {
 public:
  virtual ~TickIo() = default;
  // Carries out `call` and returns true, or queues it and returns false, and
  // then resumes call.waiting once the call is done (never from inside submit).
  virtual bool submit(TickCall& call) = 0;
};

// Every call at once, on the call's cycler and this pacer; errors are kept in the call.
class DirectTickIo : public TickIo {
 public:
  explicit DirectTickIo(Pacer& pacer) : pacer_(pacer) {}
  bool submit(TickCall& call) override;

 private:
  Pacer& pacer_;
};

class ReadingCheck;     // reading_check.h
struct ReadingVerdict;  // reading_check.h
class SetPointSource;   // set_point_source.h

class Runner {
 public:
  Runner(Cycler& cycler, ParasiticLoad& load, LiveAnalysis& analysis, RunRecorder& recorder, Pacer& pacer,
         const std::atomic<bool>& stop_requested);
  ~Runner();
  Runner(const Runner&) = delete;
  Runner& operator=(const Runner&) = delete;

  // Called about once a second of run time.
  void on_progress(std::function<void(const Progress&)> f) { progress_ = std::move(f); }
  // A second stop request, for this run alone (the first may be a campaign's
  // or the whole process's): either one stops the run as an operator stop.
  void stop_also_on(const std::atomic<bool>& run_stop) { run_stop_ = &run_stop; }

  // Runs the plan to its end. Never throws: every failure becomes the result's
  // outcome and reason, after the stand has been left safe.
  RunResult run(const RunPlan& plan);
  // The same, with the per-tick device calls carried out by `io` (the
  // orchestrator's, for many runs on one thread). `plan` and `io` must outlive the task.
  Task<RunResult> run_async(const RunPlan& plan, TickIo& io);

  RunState state() const { return machine_.state(); }

 private:
  // Returns the cycler's system id (its identification).
  std::string prepare(const RunPlan& plan);
  Task<> loop(const RunPlan& plan, RunResult& result);
  Task<> stop_safely(RunResult& result);
  // The per-tick device calls, through io_.
  Task<SetPointResult> set_current(double current_a);
  Task<StandReading> read();
  Task<std::chrono::nanoseconds> wait_for_tick(long tick);
  // The pieces of the loop's tick (runner.cc), in the order it takes them.
  void start_playing(const RunPlan& plan, const SetPointSource& source, double setpoint_a);
  void switch_relays(const RunPlan& plan, ReadingCheck& check);
  // The cycler's answer to a set point: the reason the run ends, or empty.
  std::string take_answer(const RunPlan& plan, SetPointResult taken, double setpoint_a, RunResult& result);
  // How late the tick started (real time): the reason the run ends, or empty.
  std::string note_lateness(const RunPlan& plan, std::chrono::nanoseconds lateness, RunResult& result);
  SampleRow record_sample(const StandReading& reading, double time_s, double setpoint_a);
  // The cycler ended the test on its own: the result says how; false while it runs.
  bool ended_by_cycler(const StandReading& reading, double time_s, const SetPointSource& source, RunResult& result);
  // A reading that failed a check: the run ends there (as planned at a cut-off).
  void end_on(const ReadingVerdict& verdict, double time_s, RunResult& result);
  // A lost link, re-established and the play resumed when the plan allows;
  // false when the error is to end the run.
  bool resume_after(const DeviceError& e, const RunPlan& plan, const SetPointSource& source, double setpoint_a,
                    ReadingCheck& check, RunResult& result);
  void fail(RunResult& result, double time_s, EndKind kind, std::string why);
  // Reads the stand after the stop: whether it was shown safe, and what was seen.
  // `judge`: the current balance decides (the stand was energised, or the
  // relays did not answer); else the stand is only read, for the final sample.
  struct StopCheck {
    bool unsafe = false;
    std::string note;
    std::optional<SampleRow> final_sample;  // the last reading, after output off and relays open
  };
  Task<StopCheck> verify_safe(const RunPlan& plan, bool relays_opened, bool judge);
  // The record's last rows: the final sample and the state event saying
  // whether the stop left the stand safe.
  void record_final_state(const StopCheck& check, bool output_off, bool relays_opened);
  void record_event(double time_s, EventKind kind, std::string detail);
  void apply(const AnalysisOutput& out);
  double scheduled_resistance(const RunPlan& plan, double time_s) const;
  // What the source says happened (steps begun and ended, disagreements), into the recorder.
  void record_source();

  Cycler& cycler_;
  ParasiticLoad& load_;
  LiveAnalysis& analysis_;
  RunRecorder& recorder_;
  Pacer& pacer_;
  const std::atomic<bool>& stop_requested_;
  const std::atomic<bool>* run_stop_ = nullptr;
  RunStateMachine machine_;
  std::function<void(const Progress&)> progress_;
  double now_s_ = 0;
  double last_sample_s_ = 0;  // the time of the last sample taken
  double connected_ohm_ = kOpenCircuitOhm;  // as last commanded
  double accepted_setpoint_a_ = 0;  // the last set point the cycler took
  long next_tick_ = 1;              // the pacer's next tick, also after the loop
  std::deque<double> throttle_times_s_;  // rejections within the window (bounded)
  std::deque<double> late_times_s_;      // late ticks within the window (bounded)
  const RunPlan* plan_ = nullptr;  // during run()
  TickIo* io_ = nullptr;           // during run()
  std::optional<ProcedureProgram> program_;  // a procedure run, during run()
  std::unique_ptr<SetPointSource> source_;   // what the run plays, during loop() and the stop
  bool energised_ = false;          // direct mode was started or a relay connected
  bool started_ = false;            // the loop began (the stand was prepared)
  StopCheck final_check_;           // what the stop's readings showed
  bool recorder_failed_ = false;
  std::string recorder_error_;
};

}  // namespace hilstand
