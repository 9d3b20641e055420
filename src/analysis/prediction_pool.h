#pragma once
// The workers that make the live predictions of every run in real time, sized
// to the machine: a 10 Hz loop hands a prediction over and never waits for it.
// What happens when they cannot keep up is bounded and counted, never queued
// without end:
// - each run has at most one prediction in the pool (PrognoserAnalysis skips
//   and counts one that falls due while its last is still queued or running);
// - a prediction that waited longer than `max_wait` for a worker is dropped,
//   and counted as stale: its answer would be about a state long gone.
// The pool reads the steady clock for that wait (it is real time by nature,
// like a socket's deadline); inline, virtual-time runs never use it.

#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace hilstand::analysis {

struct PredictionPoolStats {
  std::uint64_t submitted = 0;
  std::uint64_t run = 0;
  std::uint64_t stale = 0;        // dropped after waiting longer than max_wait
  std::size_t max_queued = 0;     // most jobs waiting at once
  std::chrono::nanoseconds max_wait{0};  // longest wait of a job that ran
};

class PredictionPool {
 public:
  // workers = 0: one per hardware thread (at least one). `nice` > 0 lowers
  // the workers' scheduling priority by that much (setpriority on each
  // worker thread), so that on a loaded machine the 10 Hz loop is served
  // before the predictions: they are delayed, the ticks are not.
  explicit PredictionPool(std::size_t workers = 0, std::chrono::milliseconds max_wait = std::chrono::seconds(5),
                          int nice = 0);
  ~PredictionPool();  // lets the jobs already queued run (or go stale), then joins
  PredictionPool(const PredictionPool&) = delete;
  PredictionPool& operator=(const PredictionPool&) = delete;

  // `job` runs on a worker; `on_stale` runs instead (on that worker) when the
  // job waited longer than max_wait. Exactly one of them runs.
  void submit(std::function<void()> job, std::function<void()> on_stale);

  std::size_t workers() const { return threads_.size(); }
  std::chrono::milliseconds max_wait() const { return max_wait_; }
  PredictionPoolStats stats() const;

 private:
  struct Job {
    std::function<void()> run, stale;
    std::chrono::steady_clock::time_point queued;
  };
  void worker_loop();

  std::chrono::milliseconds max_wait_;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::deque<Job> queue_;
  bool quit_ = false;
  PredictionPoolStats stats_;
  std::vector<std::thread> threads_;
};

}  // namespace hilstand::analysis
