// Prognosis speed ("Performance"): one full sigma-point prediction at
// t = 0, the completion-probability estimate, and the cost against the horizon.
// Run: build/bin/hilstand-bench-prognosis (or tools/bench --benchmark_filter=Predict).

#include <benchmark/benchmark.h>

#include <Eigen/Cholesky>
#include <cmath>
#include <string>
#include <vector>

#include "demand/flight_plan.h"
#include "demand/power_demand.h"
#include "model/battery_file.h"
#include "prognosis/completion_probability.h"
#include "prognosis/predictor.h"

namespace hilstand {
namespace {

BatteryParams edge() {
  return load_battery_file(std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/edge540-pack.toml").params;
}
PowerDemand plan() {
  return sample_power_demand(
      load_flight_plan(std::string(HILSTAND_SOURCE_DIR) + "/profiles/flightplans/edge540-sample.toml"),
      BatteryStringId::kB12);
}

// A UKF-shaped belief: 7 sigma points (n = 3, alpha = 1, kappa = 0) around a
// full pack with a 1 % SOC spread, as the estimator gives after it has settled.
PackBelief belief(const BatteryModel& m) {
  const BatteryState mean = m.full_state();
  Eigen::Matrix3d P = Eigen::Matrix3d::Zero();
  P.diagonal() << std::pow(0.01 * m.params().C_max_c, 2), std::pow(0.02 * m.params().C_cp0_f, 2),
      std::pow(0.02 * m.params().C_s_f, 2);
  const Eigen::Matrix3d L = (3.0 * P).llt().matrixL();
  std::vector<BatteryState> chi{mean};
  std::vector<double> w{0.0};
  for (int sign : {1, -1}) {
    for (int c = 0; c < 3; ++c) {
      chi.emplace_back(mean + sign * L.col(c));
      w.push_back(1.0 / 6.0);
    }
  }
  return belief_from_sigma_points(m, chi, w);
}

std::vector<PackBelief> two_packs() {
  const BatteryModel m(edge());
  return {belief(m), belief(m)};
}

void BM_PredictAtStart(benchmark::State& state) {
  const PowerDemand d = plan();
  const std::vector<PackBelief> packs = two_packs();
  Predictor p;
  std::size_t trajectories = 0;
  for (auto _ : state) {
    const Prediction pr = p.predict(0.0, packs, d);
    benchmark::DoNotOptimize(pr.soc_at_end.min);
    trajectories = pr.trajectories;
  }
  state.counters["trajectories"] = static_cast<double>(trajectories);
}
BENCHMARK(BM_PredictAtStart)->Unit(benchmark::kMillisecond);

// Arguments: samples, threads (1: the default; 0: one per core). Wall-clock time,
// since the work is spread over threads.
void BM_CompletionProbabilityAtStart(benchmark::State& state) {
  const PowerDemand d = plan();
  const std::vector<PackBelief> packs = two_packs();
  CompletionOptions o;
  o.samples = static_cast<std::size_t>(state.range(0));
  o.threads = static_cast<unsigned>(state.range(1));
  CompletionEstimator e(o);
  for (auto _ : state) benchmark::DoNotOptimize(e.estimate(0.0, packs, d).completed);
  const CompletionEstimate last = e.estimate(0.0, packs, d);
  state.counters["probability"] = last.probability;
  state.counters["std_error"] = last.standard_error;
}
BENCHMARK(BM_CompletionProbabilityAtStart)
    ->ArgsProduct({{2500, 10000}, {1, 0}})
    ->ArgNames({"samples", "threads"})
    ->UseRealTime()
    ->Unit(benchmark::kMillisecond);

// Cost against the horizon when nothing stops early: a constant 20 W (well
// inside the packs' charge for 10 h), so every trajectory runs to the end.
void BM_PredictHorizonConstantDemand(benchmark::State& state) {
  const auto n = static_cast<std::size_t>(state.range(0) * 10);
  const PowerDemand d(std::vector<double>(n + 1, 20.0), 0.1, 0.3, 0.3);
  const std::vector<PackBelief> packs = two_packs();
  Predictor p;
  for (auto _ : state) benchmark::DoNotOptimize(p.predict(0.0, packs, d).soc_at_end.min);
  state.counters["steps"] = static_cast<double>(n);
}
BENCHMARK(BM_PredictHorizonConstantDemand)->Arg(810)->Arg(3600)->Arg(36000)->Unit(benchmark::kMillisecond);

// The sample plan with its first cruise (segment 2, 60-325 s) repeated to the
// horizon: the packs reach 17 V long before 10 h and the trajectories stop there.
void BM_PredictHorizonRepeatedCruise(benchmark::State& state) {
  const PowerDemand base = plan();
  const auto n = static_cast<std::size_t>(state.range(0) * 10);
  std::vector<double> w(base.median_w().begin(), base.median_w().begin() + 600);
  while (w.size() < n + 1) w.push_back(base.median_w()[600 + (w.size() - 600) % 2650]);
  const PowerDemand d(w, 0.1, 0.3, 0.3);
  const std::vector<PackBelief> packs = two_packs();
  Predictor p;
  for (auto _ : state) benchmark::DoNotOptimize(p.predict(0.0, packs, d).end_time_s.max);
}
BENCHMARK(BM_PredictHorizonRepeatedCruise)->Arg(810)->Arg(3600)->Arg(36000)->Unit(benchmark::kMillisecond);

}  // namespace
}  // namespace hilstand

BENCHMARK_MAIN();
