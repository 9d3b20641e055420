#include "runner/orchestrator.h"

#include <fmt/format.h>

#include <exception>
#include <map>
#include <optional>
#include <stdexcept>

namespace hilstand {

struct Orchestrator::Entry {
  OrchestratedRun spec;
  std::atomic<bool> stop{false};
  std::unique_ptr<Runner> runner;
  std::optional<Task<RunResult>> task;
  bool ended = false;
};

Orchestrator::Orchestrator(Pacer& pacer, const std::atomic<bool>& stop_all) : pacer_(pacer), stop_all_(stop_all) {}

Orchestrator::~Orchestrator() = default;

std::size_t Orchestrator::add(OrchestratedRun run) {
  if (!run.cycler || !run.load || !run.analysis || !run.recorder) {
    throw std::invalid_argument(fmt::format("orchestrator: run '{}' lacks a device, its analysis or its recorder", run.name));
  }
  auto entry = std::make_unique<Entry>();
  entry->spec = std::move(run);
  entries_.push_back(std::move(entry));
  results_.emplace_back();
  return entries_.size() - 1;
}

void Orchestrator::stop(std::size_t index) {
  if (index < entries_.size()) entries_[index]->stop.store(true);
}

RunState Orchestrator::state(std::size_t index) const {
  if (index >= entries_.size() || !entries_[index]->runner) return RunState::kIdle;
  return entries_[index]->runner->state();
}

bool Orchestrator::submit(TickCall& call) {
  (call.kind == TickCall::Kind::kTick ? tick_calls_ : device_calls_).push_back(&call);
  return false;  // resumed by run() once carried out
}

void Orchestrator::start_new() {
  while (next_to_start_ < entries_.size()) {
    Entry& e = *entries_[next_to_start_];
    active_.push_back(next_to_start_++);
    e.runner = std::make_unique<Runner>(*e.spec.cycler, *e.spec.load, *e.spec.analysis, *e.spec.recorder, pacer_, e.stop);
    if (e.spec.progress) e.runner->on_progress(e.spec.progress);
    e.task.emplace(e.runner->run_async(e.spec.plan, *this));
    e.task->start();  // prepares the stand (its own calls, at once) and runs to its first wait
  }
  stats_.most_runs = std::max(stats_.most_runs, active_.size());
}

void Orchestrator::resume_ready() {
  // A resumed run may queue its next call (into the lists, never into ready_).
  std::vector<std::coroutine_handle<>> ready;
  ready.swap(ready_);
  for (auto h : ready) h.resume();
}

void Orchestrator::finish_ended() {
  for (std::size_t k = 0; k < active_.size();) {
    const std::size_t index = active_[k];
    Entry& e = *entries_[index];
    if (!e.task->done()) {
      ++k;
      continue;
    }
    active_.erase(active_.begin() + static_cast<long>(k));
    e.ended = true;
    RunResult& result = results_[index];
    try {
      result = e.task->result();
    } catch (const std::exception& ex) {  // Runner::run_async catches every std::exception: not expected
      result.outcome = RunOutcome::kFailed;
      result.end_kind = EndKind::kError;
      result.state = RunState::kFailed;
      result.reason = fmt::format("the run ended with an error outside its loop: {}", ex.what());
    } catch (...) {
      result.outcome = RunOutcome::kFailed;
      result.end_kind = EndKind::kError;
      result.state = RunState::kFailed;
      result.reason = "the run ended with an unknown error outside its loop";
    }
    e.task.reset();
    if (e.spec.on_end) {
      // The other runs are mid-flight: nothing from here may escape the loop.
      try {
        e.spec.on_end(result);
      } catch (const std::exception& ex) {
        result.reason += fmt::format("; after the run ended: {}", ex.what());
      }
    }
  }
}

void Orchestrator::carry_device_calls() {
  std::vector<TickCall*> calls;
  calls.swap(device_calls_);
  std::map<TickLink*, std::vector<TickCall*>> by_link;  // ordered: the same order every tick
  for (TickCall* c : calls) {
    TickLink* link = c->cycler->tick_link();
    if (!link) {
      carry_directly(*c);
      ++stats_.device_calls;
      continue;
    }
    by_link[link].push_back(c);
  }
  for (auto& [link, group] : by_link) {
    try {
      link->carry(group);
    } catch (...) {
      // The link failed as a whole: every channel on it hears of it.
      const std::exception_ptr error = std::current_exception();
      for (TickCall* c : group) {
        if (!c->error) c->error = error;
      }
    }
    ++stats_.device_batches;
    stats_.device_calls += static_cast<long>(group.size());
  }
  for (TickCall* c : calls) ready_.push_back(c->waiting);
}

std::vector<RunResult> Orchestrator::run() {
  auto work_from = std::chrono::steady_clock::now();
  std::optional<std::chrono::steady_clock::time_point> first_tick;
  for (;;) {
    if (stop_all_.load()) {
      for (auto& e : entries_) e->stop.store(true);
    }
    start_new();
    resume_ready();
    finish_ended();
    if (next_to_start_ < entries_.size() || !ready_.empty()) continue;
    if (!device_calls_.empty()) {
      carry_device_calls();
      continue;
    }
    if (!tick_calls_.empty()) {
      const auto now = std::chrono::steady_clock::now();
      stats_.tick_work_ms.push_back(std::chrono::duration<double, std::milli>(now - work_from).count());
      std::vector<TickCall*> calls;
      calls.swap(tick_calls_);
      std::chrono::nanoseconds lateness{0};
      std::exception_ptr error;
      try {
        lateness = pacer_.wait_for_tick(++tick_);
      } catch (...) {
        error = std::current_exception();  // e.g. the simulator's clock would not advance: every run hears of it
      }
      work_from = std::chrono::steady_clock::now();
      ++stats_.ticks;
      if (pacer_.real_time()) {
        stats_.tick_lateness_ms.push_back(std::chrono::duration<double, std::milli>(lateness).count());
        if (!first_tick) first_tick = work_from;
        stats_.schedule_drift_ms = std::chrono::duration<double, std::milli>(work_from - *first_tick).count() -
                                   100.0 * static_cast<double>(stats_.tick_lateness_ms.size() - 1);
      }
      for (TickCall* c : calls) {
        c->lateness = lateness;
        c->error = error;
        ready_.push_back(c->waiting);
      }
      continue;
    }
    if (active_.empty()) break;
    // Every run must wait on something the loop carries out; one that does not
    // would hang here. Said, rather than spun on.
    throw std::logic_error("orchestrator: runs are active but none waits for a call or a tick");
  }
  return results_;
}

}  // namespace hilstand
