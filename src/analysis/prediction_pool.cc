#include "analysis/prediction_pool.h"

#include <sys/resource.h>
#include <cerrno>
#include <unistd.h>

#include <algorithm>

namespace hilstand::analysis {

PredictionPool::PredictionPool(std::size_t workers, std::chrono::milliseconds max_wait, int nice) : max_wait_(max_wait) {
  if (workers == 0) workers = std::max(1u, std::thread::hardware_concurrency());
  threads_.reserve(workers);
  for (std::size_t k = 0; k < workers; ++k) {
    threads_.emplace_back([this, nice] {
      // Linux schedules threads alone: the nice value of this one only. A
      // failure leaves it at the loop's priority, which is merely less kind.
      if (nice > 0) {
        // Relative to the niceness it was started with (the loop's).
        const auto tid = static_cast<id_t>(::gettid());
        errno = 0;
        const int now = ::getpriority(PRIO_PROCESS, tid);
        if (errno == 0) (void)::setpriority(PRIO_PROCESS, tid, std::min(now + nice, 19));
      }
      worker_loop();
    });
  }
}

PredictionPool::~PredictionPool() {
  {
    std::lock_guard lock(mutex_);
    quit_ = true;
  }
  wake_.notify_all();
  for (auto& t : threads_) t.join();
}

void PredictionPool::submit(std::function<void()> job, std::function<void()> on_stale) {
  {
    std::lock_guard lock(mutex_);
    queue_.push_back({std::move(job), std::move(on_stale), std::chrono::steady_clock::now()});
    ++stats_.submitted;
    stats_.max_queued = std::max(stats_.max_queued, queue_.size());
  }
  wake_.notify_one();
}

PredictionPoolStats PredictionPool::stats() const {
  std::lock_guard lock(mutex_);
  return stats_;
}

void PredictionPool::worker_loop() {
  std::unique_lock lock(mutex_);
  for (;;) {
    wake_.wait(lock, [this] { return quit_ || !queue_.empty(); });
    if (queue_.empty()) return;  // quit, and nothing left: every job submitted was run or dropped
    Job job = std::move(queue_.front());
    queue_.pop_front();
    const auto waited = std::chrono::steady_clock::now() - job.queued;
    const bool stale = waited > max_wait_;
    if (stale) {
      ++stats_.stale;
    } else {
      ++stats_.run;
      stats_.max_wait = std::max(stats_.max_wait, std::chrono::duration_cast<std::chrono::nanoseconds>(waited));
    }
    lock.unlock();
    if (stale) {
      if (job.stale) job.stale();
    } else {
      job.run();
    }
    lock.lock();
  }
}

}  // namespace hilstand::analysis
