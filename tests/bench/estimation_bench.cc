// Estimation speed ("Performance"): one battery-model step, one pack
// UKF predict+update, and a 10 Hz hour of estimation for two packs. Targets on
// the 2-core machine: model step < 50 ns, pack UKF step < 2 us, no allocation.
// Run: build/bin/hilstand-bench-estimation --benchmark_min_time=0.2
//      (or tools/bench --benchmark_filter='Model|Ukf|Hour').

#include <benchmark/benchmark.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>
#include <string>
#include <vector>

#include "estimation/pack_estimator.h"
#include "model/battery_file.h"
#include "model/battery_string.h"

// Counts heap allocations so each benchmark can report allocations per step;
// a replaced operator new is the only way to see them all.
namespace {
std::atomic<long> g_allocations{0};
}  // namespace
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
#pragma GCC diagnostic pop

namespace hilstand {
namespace {

BatteryParams edge() {
  return load_battery_file(std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/edge540-pack.toml").params;
}

// A flight-like string current at 10 Hz (climb, cruise segments, landing).
double flight_current_a(double t_s) {
  const double tt = std::fmod(t_s, 810.0);
  const double base = tt < 60 ? 15.0 + 17.0 * tt / 60.0 : tt < 325 ? 19.0 : tt < 550 ? 29.0 : tt < 690 ? 18.0 : 10.0;
  return base + 1.5 * std::sin(7.0 * t_s);
}

void report_allocations(benchmark::State& state, long before) {
  state.counters["allocs_per_step"] = benchmark::Counter(
      static_cast<double>(g_allocations.load() - before) / static_cast<double>(state.iterations()));
}

void BM_ModelStepEuler(benchmark::State& state) {
  const BatteryModel m(edge());
  BatteryState x = m.state_at_soc(0.9);
  const long before = g_allocations.load();
  for (auto _ : state) {
    x = m.step(x, 20.0, 1e-6);  // tiny dt keeps the state in range for any iteration count
    benchmark::DoNotOptimize(x);
  }
  report_allocations(state, before);
}
BENCHMARK(BM_ModelStepEuler);

// predict_to + propose + accept: the filter step alone.
void BM_PackUkfPredictUpdate(benchmark::State& state) {
  const BatteryParams p = edge();
  PackEstimator est(p, 0.8, default_pack_settings(p));
  const BatteryModel m(p);
  const BatteryState truth = m.state_at_soc(0.8);
  double t = 0;
  const long before = g_allocations.load();
  for (auto _ : state) {
    t += 0.1;
    est.predict_to(t, 20.0);
    const auto proposal = est.propose(m.voltage_v(truth));
    benchmark::DoNotOptimize(est.accept(proposal));
  }
  report_allocations(state, before);
}
BENCHMARK(BM_PackUkfPredictUpdate);

// PackEstimator::step: predict, update and the full output (posterior sigma points).
void BM_PackUkfStepWithOutput(benchmark::State& state) {
  const BatteryParams p = edge();
  PackEstimator est(p, 0.8, default_pack_settings(p));
  const BatteryModel m(p);
  const BatteryState truth = m.state_at_soc(0.8);
  double t = 0;
  const long before = g_allocations.load();
  for (auto _ : state) {
    t += 0.1;
    benchmark::DoNotOptimize(est.step({t, 20.0, m.voltage_v(truth)}));
  }
  report_allocations(state, before);
}
BENCHMARK(BM_PackUkfStepWithOutput);

// One hour at 10 Hz (36 000 samples) for two packs, truth simulated outside the
// timed region; the time is for the estimators alone.
void BM_TwoPacksHour10Hz(benchmark::State& state) {
  BatteryParams b2 = edge();
  b2.q_max_c -= 600;
  b2.C_max_c -= 600;
  const std::vector<BatteryParams> packs = {edge(), b2};
  constexpr int kSamples = 36000;
  std::vector<PackSample> data[2];
  BatteryString truth(packs, 1.0);
  for (int k = 0; k < kSamples; ++k) {
    const double t = 0.1 * (k + 1);
    const double i = truth.step(flight_current_a(t) * 0.3, BatteryString::kOpen, 0.1);  // 6.2 A mean: SOC 1 -> ~0.05 in the hour
    for (int j = 0; j < 2; ++j) data[j].push_back({t, i, truth.pack_voltage_v(static_cast<std::size_t>(j))});
  }
  long allocs = 0;
  for (auto _ : state) {
    std::vector<PackEstimator> est;
    for (const auto& p : packs) est.emplace_back(p, 0.9, default_pack_settings(p));
    const long before = g_allocations.load();
    double soc = 0;
    for (int k = 0; k < kSamples; ++k)
      for (int j = 0; j < 2; ++j) soc += est[static_cast<std::size_t>(j)].step(data[j][static_cast<std::size_t>(k)]).soc;
    allocs += g_allocations.load() - before;
    benchmark::DoNotOptimize(soc);
  }
  state.counters["allocs_per_step"] =
      benchmark::Counter(static_cast<double>(allocs) / (2.0 * kSamples * static_cast<double>(state.iterations())));
  state.counters["ns_per_pack_step"] = benchmark::Counter(
      2.0 * kSamples * static_cast<double>(state.iterations()),
      benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_TwoPacksHour10Hz)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace hilstand
BENCHMARK_MAIN();
