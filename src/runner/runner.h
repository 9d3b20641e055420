#pragma once
// The live runner: replays a current profile on a stand at 10 Hz, switches the
// parasitic load on schedule, watches the software limits, feeds the live
// analysis every sample and records everything. Every way out goes through
// RunState::kStopping, which switches the output off and opens the relays.

#include <atomic>
#include <chrono>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "model/load_profile.h"
#include "runner/records.h"
#include "runner/run_state.h"
#include "runner/stand.h"

namespace hilstand {

struct ParasiticStep {
  double at_s = 0;
  double resistance_ohm = 0;
  std::optional<double> until_s;
};

struct SoftwareLimits {
  double pack_min_voltage_v = 17.0;  // the paper's per-pack cut-off: ends the run as planned
  double pack_max_voltage_v = 21.25;
  double max_discharge_current_a = 100.0;
  double max_charge_current_a = 0.0;
  std::chrono::milliseconds watchdog{2000};  // programmed into the cycler
};

struct RunPlan {
  LoadProfile profile;  // current set points, replayed from profile.start_s()
  std::vector<ParasiticStep> parasitic;
  SoftwareLimits limits;
  std::size_t packs = 2;
  int max_reconnects = 0;  // 0: a lost link aborts the run
  std::chrono::milliseconds tick{100};
};

struct RunResult {
  RunState state = RunState::kIdle;
  RunOutcome outcome = RunOutcome::kFailed;  // a cut-off is a completed run (ended as planned)
  bool reached_cutoff = false;
  std::string reason;
  long ticks = 0;
  int throttle_rejections = 0;
  int reconnects = 0;
  bool data_complete = false;  // every row reached the recorder and was flushed
  std::vector<double> tick_lateness_ms;  // real-time mode only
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
  virtual void flush() = 0;                   // commits what is buffered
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
};

struct Progress {
  double time_s = 0;
  double total_s = 0;
  std::vector<double> pack_voltage_v;
  std::string analysis;  // LiveAnalysis::status_line()
};

class Runner {
 public:
  Runner(Cycler& cycler, ParasiticLoad& load, LiveAnalysis& analysis, RunRecorder& recorder, Pacer& pacer,
         const std::atomic<bool>& stop_requested);

  // Called about once a second of run time.
  void on_progress(std::function<void(const Progress&)> f) { progress_ = std::move(f); }

  // Runs the plan to its end. Never throws: every failure becomes the result's
  // outcome and reason, after the stand has been left safe.
  RunResult run(const RunPlan& plan);

  RunState state() const { return machine_.state(); }

 private:
  void prepare(const RunPlan& plan);
  void loop(const RunPlan& plan, RunResult& result);
  void stop_safely(RunResult& result);
  void record_event(double time_s, EventKind kind, std::string detail);
  void apply(const AnalysisOutput& out);
  double scheduled_resistance(const RunPlan& plan, double time_s) const;

  Cycler& cycler_;
  ParasiticLoad& load_;
  LiveAnalysis& analysis_;
  RunRecorder& recorder_;
  Pacer& pacer_;
  const std::atomic<bool>& stop_requested_;
  RunStateMachine machine_;
  std::function<void(const Progress&)> progress_;
  double now_s_ = 0;
  double connected_ohm_ = 0;
  bool recorder_failed_ = false;
  std::string recorder_error_;
};

}  // namespace hilstand
