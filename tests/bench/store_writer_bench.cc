// Ingest of many concurrent runs through one StoreWriter (one connection, one
// writer thread, WAL, synchronous=FULL, a real file): 256 runs, driven by 4
// threads as I/O threads would drive their channels, each run at 10 Hz
// handing over a sample, two pack estimates, a prediction of the string and
// both packs every 2 s and an event (committed at once) every 10 s, for 30 s
// of run time. `fast`: as fast as the writer lets the runs go (virtual time);
// `paced`: each tick on the wall clock's 100 ms, as on hardware (30 s of wall
// time). Reports rows/s sustained, each transaction's time (BEGIN to COMMIT,
// the fsync included) at p50/p99/max, an event's round trip (add_event until
// durable) at p50/p99/max, and the most rows one run and all runs had waiting.

#include <benchmark/benchmark.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <mutex>
#include <thread>

#include "run_row_mix.h"
#include "store/store_writer.h"

namespace {

using namespace hilstand;
using namespace hilstand::store;
using Clock = std::chrono::steady_clock;

constexpr int kRuns = 256, kThreads = 4, kTicks = 300;

std::string fresh_dir() {
  std::string pattern = (std::filesystem::temp_directory_path() / "hilstand-bench-XXXXXX").string();
  return ::mkdtemp(pattern.data());
}

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5)];
}

// One tick of one run (run_row_mix.h), its event written and waited for until durable.
void tick(StoreWriter& w, std::int64_t run, int t, std::vector<double>& event_ms) {
  const double time_s = t * 0.1;
  hilstand::bench::add_tick_rows(w, run, t, time_s);
  if (hilstand::bench::tick_has_event(t)) {
    const auto started = Clock::now();
    w.add_event(run, {time_s, EventKind::kInfo, "checkpoint"});
    event_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - started).count());
  }
}

void BM_StoreWriter256Runs(benchmark::State& state) {
  const bool paced = state.range(0) == 1;
  for (auto _ : state) {
    const std::string dir = fresh_dir();
    double rows_per_s = 0;
    WriterStats stats;
    std::vector<double> event_ms;
    {
      StoreWriter writer(dir + "/bench.db");
      std::vector<std::int64_t> ids;
      for (int i = 0; i < kRuns; ++i) {
        RunHeader h;
        h.experiment_name = "bench";
        h.experiment_path = "bench.toml";
        h.experiment_text = "bench";
        h.hilstand_version = "bench";
        h.stand_identity = "bench";
        ids.push_back(writer.begin_run(h));
      }
      std::mutex events_mutex;
      const auto started = Clock::now();
      std::vector<std::thread> threads;
      for (int th = 0; th < kThreads; ++th) {
        threads.emplace_back([&, th] {
          std::vector<double> mine;
          for (int t = 0; t < kTicks; ++t) {
            if (paced) std::this_thread::sleep_until(started + std::chrono::milliseconds(100) * t);
            for (int i = th; i < kRuns; i += kThreads) tick(writer, ids[i], t, mine);
          }
          for (int i = th; i < kRuns; i += kThreads) {
            writer.end_run(ids[i], RunOutcome::kCompleted, "done", std::chrono::system_clock::now());
          }
          const std::lock_guard lock(events_mutex);
          event_ms.insert(event_ms.end(), mine.begin(), mine.end());
        });
      }
      for (auto& t : threads) t.join();
      const double wall_s = std::chrono::duration<double>(Clock::now() - started).count();
      stats = writer.stats();
      rows_per_s = static_cast<double>(stats.rows_committed) / wall_s;
    }
    std::filesystem::remove_all(dir);
    state.counters["rows_per_s"] = rows_per_s;
    state.counters["rows"] = static_cast<double>(stats.rows_committed);
    state.counters["commits"] = static_cast<double>(stats.commits);
    state.counters["commit_p50_ms"] = quantile(stats.commit_ms, 0.5);
    state.counters["commit_p99_ms"] = quantile(stats.commit_ms, 0.99);
    state.counters["commit_max_ms"] = quantile(stats.commit_ms, 1.0);
    state.counters["event_p50_ms"] = quantile(event_ms, 0.5);
    state.counters["event_p99_ms"] = quantile(event_ms, 0.99);
    state.counters["event_max_ms"] = quantile(event_ms, 1.0);
    state.counters["queue_max_rows"] = static_cast<double>(stats.max_queue_rows);
    state.counters["pending_max_rows"] = static_cast<double>(stats.max_pending_rows);
    state.counters["failed"] = static_cast<double>(stats.failed_commits + stats.runs_failed);
  }
}
BENCHMARK(BM_StoreWriter256Runs)->ArgName("paced")->Arg(0)->Arg(1)->Iterations(1)->UseRealTime()->Unit(benchmark::kSecond);

}  // namespace

BENCHMARK_MAIN();
