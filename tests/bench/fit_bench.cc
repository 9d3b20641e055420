// hilstand fit's two targets (src/fit/README.md): the paper's per-pack q_max /
// R_s fit on an 810 s run at 10 Hz (under 100 ms), and a full-parameter fit on
// a 3000-sample discharge (under 5 s).

#include <benchmark/benchmark.h>

#include <cmath>
#include <string>

#include "fit/fit.h"
#include "model/battery_file.h"

namespace {

using namespace hilstand;

BatteryParams file_params(const std::string& name) {
  return load_battery_file(std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/" + name).params;
}

void BM_PerPackFit810s10Hz(benchmark::State& state) {
  const BatteryParams nominal = file_params("edge540-pack.toml");
  BatteryParams truth = nominal;
  truth.q_max_c *= 1.02;
  truth.R_s_ohm *= 1.1;
  std::vector<double> t, i;
  for (int k = 0; k <= 8100; ++k) {
    t.push_back(0.1 * k);
    const double phase = std::fmod(0.1 * k, 120.0);
    i.push_back(k == 0 ? 0.0 : phase < 20 ? 35.0 : phase < 80 ? 15.0 : phase < 100 ? 25.0 : 2.0);
  }
  const fit::DataSet d = fit::synthetic_data_set("pack", truth, t, i, 1.0, 0.01, 0.05, 1);
  fit::FitResult r;
  for (auto _ : state) {
    r = fit::fit({d}, nominal, fit::FitOptions{});
    benchmark::DoNotOptimize(r.fitted);
  }
  state.counters["rows"] = double(t.size());
  state.counters["iterations"] = r.solver.iterations;
  state.counters["q_max_err_pct"] = 100 * (r.fitted.q_max_c / truth.q_max_c - 1);
  state.counters["R_s_err_pct"] = 100 * (r.fitted.R_s_ohm / truth.R_s_ohm - 1);
}
BENCHMARK(BM_PerPackFit810s10Hz)->Unit(benchmark::kMillisecond);

void BM_FullFit3000Samples(benchmark::State& state) {
  const BatteryParams start = file_params("nasa-18650-cell.toml");
  BatteryParams truth = start;
  truth.q_max_c *= 0.97;
  truth.R_s_ohm *= 1.3;
  truth.C_s_f *= 0.8;
  truth.R_cp0_ohm *= 0.8;
  truth.C_cp0_f *= 1.4;
  std::vector<double> t, i;
  for (int k = 0; k < 3000; ++k) {
    t.push_back(k);
    i.push_back(k == 0 ? 0.0 : std::fmod(k, 90.0) < 30.0 ? 3.0 : 0.5);
  }
  const fit::DataSet d = fit::synthetic_data_set("pulses", truth, t, i, 1.0, 0.005, 0.005, 2);
  fit::FitOptions o;
  o.free = fit::all_params();
  fit::FitResult r;
  for (auto _ : state) {
    r = fit::fit({d}, start, o);
    benchmark::DoNotOptimize(r.fitted);
  }
  state.counters["rows"] = double(t.size());
  state.counters["iterations"] = r.solver.iterations;
  state.counters["rmse_mV"] = 1e3 * r.rmse_v;
}
BENCHMARK(BM_FullFit3000Samples)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
