#pragma once
// Many runs at once on one thread: each run is its own Runner, with
// its own state machine, limits, cross-checks and safe stop, and the
// orchestrator is the one loop that carries their per-tick device calls.
//
// A tick goes like this. Every run is resumed until it waits on a device call
// (a set point, a reading) or on the next tick. The calls waiting are then
// carried out together: those of channels sharing a cycler link in one go
// over it (TickLink::carry, pipelined: one round trip for all of them), the
// others one by one. Their runs are resumed with the answers, and so on until
// every run waits for the tick. Then the one pacer waits once (real time) or
// advances every simulated rig once (virtual time), and all runs go on.
//
// What a run does between its awaits (its analysis, its checks, its records,
// its rare calls such as a relay switch or the stop) runs on this thread too,
// so it delays the others by its own time: the prognoser's predictions go to
// a PredictionPool, never here. A run that fails, is stopped or throws ends
// alone; the others go on. Ownership: the orchestrator owns nothing of a
// run's devices, analysis or recorder; they must outlive run().

#include <atomic>
#include <chrono>
#include <cstddef>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "runner/runner.h"

namespace hilstand {

struct OrchestratedRun {
  std::string name;  // for errors and stats
  Cycler* cycler = nullptr;
  ParasiticLoad* load = nullptr;
  LiveAnalysis* analysis = nullptr;
  RunRecorder* recorder = nullptr;
  RunPlan plan;
  std::function<void(const Progress&)> progress;  // about once a second of run time
  // Called on the loop's thread when the run has ended and its stand is left
  // safe; it may add() further runs (a channel freed for the next experiment).
  std::function<void(const RunResult&)> on_end;
};

struct OrchestratorStats {
  long ticks = 0;               // ticks of the shared clock
  long device_batches = 0;      // TickLink::carry calls
  long device_calls = 0;        // set points and readings carried out
  std::size_t most_runs = 0;    // the most runs active at once
  std::vector<double> tick_lateness_ms;  // real time: each tick's start past its schedule
  // Per tick, the loop's own time: from the tick's start until every run waits
  // for the next one (device round trips included), in ms.
  std::vector<double> tick_work_ms;
  // From the first tick's start to the last's, beyond (ticks - 1) periods of
  // 100 ms: how far the 10 Hz schedule moved on late ticks (real time).
  double schedule_drift_ms = 0;
};

class Orchestrator final : private TickIo {
 public:
  // `pacer` paces every run: one wait (or one advance of the simulated rigs)
  // per tick for all of them. `stop_all` is watched every tick: set, every run
  // stops as an operator stop.
  Orchestrator(Pacer& pacer, const std::atomic<bool>& stop_all);
  ~Orchestrator() override;
  Orchestrator(const Orchestrator&) = delete;
  Orchestrator& operator=(const Orchestrator&) = delete;

  // Adds a run; returns its index (0, 1, ... in the order added). It starts
  // at the next turn of the loop. May be called before run() or from on_end.
  std::size_t add(OrchestratedRun run);
  // Asks one run to stop (an operator stop of that run alone). Thread-safe.
  void stop(std::size_t index);
  // Runs until every run added has ended; results by index.
  std::vector<RunResult> run();
  // The state of run `index` (kIdle before it starts).
  RunState state(std::size_t index) const;

  const OrchestratorStats& stats() const { return stats_; }

 private:
  struct Entry;
  bool submit(TickCall& call) override;
  void start_new();
  void resume_ready();
  void finish_ended();
  void carry_device_calls();

  Pacer& pacer_;
  const std::atomic<bool>& stop_all_;
  std::vector<std::unique_ptr<Entry>> entries_;  // by index; never shrinks
  std::vector<std::size_t> active_;              // started, not ended
  std::size_t next_to_start_ = 0;
  std::vector<std::coroutine_handle<>> ready_;
  std::vector<TickCall*> device_calls_;  // waiting: set points and readings
  std::vector<TickCall*> tick_calls_;    // waiting for the next tick
  std::vector<RunResult> results_;
  long tick_ = 0;
  OrchestratorStats stats_;
};

}  // namespace hilstand
