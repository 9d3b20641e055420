// Sample insert throughput into the results store: a 10 Hz run's rows (one
// sample and two pack estimates per tick) through ResultsStore, committed in
// batches of one second of run time (WAL, synchronous=FULL) on a real file.
// Reports rows and ticks per second of wall-clock time (the rates are over real
// time, since the commits wait for fsync); a real-time run needs 10 ticks/s.

#include <benchmark/benchmark.h>
#include <unistd.h>

#include <filesystem>

#include "store/results_store.h"

namespace {

using namespace hilstand;
using namespace hilstand::store;

std::string fresh_db() {
  std::string pattern = (std::filesystem::temp_directory_path() / "hilstand-bench-XXXXXX").string();
  return std::string(::mkdtemp(pattern.data())) + "/bench.db";
}

RunHeader header() {
  RunHeader h;
  h.experiment_name = "bench";
  h.experiment_path = "bench.toml";
  h.experiment_text = "bench";
  h.hilstand_version = "bench";
  h.stand_identity = "bench";
  return h;
}

// state.range(0): batch interval in ticks of 0.1 s (10 = the default one second).
void BM_StoreSamples(benchmark::State& state) {
  const std::string path = fresh_db();
  StoreOptions options;
  options.batch_interval_s = 0.1 * static_cast<double>(state.range(0));
  const bool with_estimates = state.range(1) != 0;
  std::int64_t rows = 0, ticks = 0;
  {
    ResultsStore store(path, options);
    const std::int64_t run = store.begin_run(header());
    double t = 0;
    for (auto _ : state) {
      SampleRow s;
      s.time_s = t;
      s.set_current_a = 20;
      s.cycler_current_a = 19.99;
      s.battery_current_a = 19.99;
      s.string_voltage_v = 40.0 - 1e-4 * t;
      s.pack_voltage_v[0] = 20.0 - 5e-5 * t;
      s.pack_voltage_v[1] = 20.0 - 5e-5 * t;
      store.add_sample(run, s);
      ++rows;
      if (with_estimates) {
        store.add_estimate(run, {t, 1, 0.9, 0.01, 20.0, 1e-3, 0.5});
        store.add_estimate(run, {t, 2, 0.9, 0.01, 20.0, 1e-3, 0.5});
        rows += 2;
      }
      ++ticks;
      t += 0.1;
    }
    store.end_run(run, RunOutcome::kCompleted, "bench", {});
  }
  state.counters["rows_per_s"] = benchmark::Counter(static_cast<double>(rows), benchmark::Counter::kIsRate);
  state.counters["ticks_per_s"] = benchmark::Counter(static_cast<double>(ticks), benchmark::Counter::kIsRate);
  std::filesystem::remove_all(std::filesystem::path(path).parent_path());
}
BENCHMARK(BM_StoreSamples)
    ->ArgsProduct({{10, 100}, {0, 1}})
    ->ArgNames({"batch_ticks", "estimates"})
    ->UseRealTime()  // commits wait on fsync: wall-clock time is the figure that matters
    ->Unit(benchmark::kMicrosecond)
    ->MinTime(2.0);

}  // namespace

BENCHMARK_MAIN();
