// build/bin/hilstand-diagnosis-figures: the figures quoted in
// src/diagnosis/README.md. Detection delay and R_p error of the default
// detector on the sample flight (shipped B1,2 current through two default
// packs, R_p switched in at 200 s) over many seeds and three noise levels, and
// the false-alarm rate on nominal runs over many simulated hours; for loads
// that come and go, the end detector's delays, each episode's R_p error, and
// the rate of false ends (a present load split in two) over many loaded hours.

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "diagnosis/noisy_run.h"
#include "diagnosis/parasitic_load.h"
#include "model/battery_file.h"

namespace {

using namespace hilstand;

struct Noise {
  std::string name;
  double current_sigma_a;
  double pack_voltage_sigma_v;
};

struct Stats {
  std::vector<double> values;
  double mean() const {
    double s = 0;
    for (double v : values) s += v;
    return values.empty() ? NAN : s / static_cast<double>(values.size());
  }
  double max() const { return values.empty() ? NAN : *std::max_element(values.begin(), values.end()); }
};

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Measure the parasitic-load detector's delays, R_p errors and false-alarm rate"};
  std::string root = HILSTAND_SOURCE_DIR;
  int seeds = 100;
  double hours = 1000;
  app.add_option("--source", root, "Source tree (for the shipped profile and pack)");
  app.add_option("--seeds", seeds, "Runs per fault case and noise level");
  app.add_option("--hours", hours, "Nominal hours per noise level for the false-alarm rate");
  CLI11_PARSE(app, argc, argv);

  const LoadProfile profile = load_profile(root + "/profiles/currents/edge540-sample-b12.csv");
  const BatteryParams pack = load_battery_file(root + "/profiles/batteries/edge540-pack.toml").params;
  const std::vector<Noise> noises = {{"low (0.05 A, 5 mV)", 0.05, 0.005},
                                     {"heavy (0.5 A, 50 mV)", 0.5, 0.05},
                                     {"1 A (1 A, 50 mV)", 1.0, 0.05}};
  const DetectorSettings settings;
  fmt::print("detector: T = {} A, n = {} consecutive samples at 10 Hz\n\n", settings.threshold_a,
             settings.consecutive_samples);
  fmt::print("| noise | R_p | detected | delay mean / max (s) | R_p error at +30 s mean / max | at +60 s mean / max |\n");
  fmt::print("|---|---|---|---|---|---|\n");
  for (const Noise& noise : noises) {
    for (double R_p_ohm : {10.0, 5.0, 1.0}) {
      Stats delay, err30, err60;
      int detected = 0;
      for (int seed = 1; seed <= seeds; ++seed) {
        NoisyRunSettings s;
        s.R_p_ohm = R_p_ohm;
        s.current_sigma_a = noise.current_sigma_a;
        s.pack_voltage_sigma_v = noise.pack_voltage_sigma_v;
        s.seed = static_cast<std::uint64_t>(seed);
        ParasiticLoadDiagnoser d(settings);
        std::optional<double> t_d;
        double at30 = NAN, at60 = NAN;
        for (const NoisyRunSample& x : simulate_noisy_run(profile, {pack, pack}, s)) {
          const DiagnosisSample out = d.update({x.time_s, x.battery_current_a, x.motor_current_a, x.voltage_v});
          if (out.detected && !t_d) t_d = out.detection_time_s;
          if (t_d && x.time_s <= *t_d + 30 + 1e-9) at30 = out.R_p_median_ohm;
          if (t_d && x.time_s <= *t_d + 60 + 1e-9) at60 = out.R_p_median_ohm;
        }
        if (!t_d) continue;
        ++detected;
        delay.values.push_back(*t_d - 200.0);
        err30.values.push_back(100 * std::abs(at30 / R_p_ohm - 1));
        err60.values.push_back(100 * std::abs(at60 / R_p_ohm - 1));
      }
      fmt::print("| {} | {} ohm | {}/{} | {:.2f} / {:.2f} | {:.2f} % / {:.2f} % | {:.2f} % / {:.2f} % |\n", noise.name,
                 R_p_ohm, detected, seeds, delay.mean(), delay.max(), err30.mean(), err30.max(), err60.mean(),
                 err60.max());
    }
  }

  fmt::print("\n| noise | nominal hours | false alarms | per hour | predicted per hour (white noise) |\n");
  fmt::print("|---|---|---|---|---|\n");
  for (const Noise& noise : noises) {
    const int runs = static_cast<int>(std::ceil(hours * 3600 / profile.end_s()));
    long alarms = 0;
    double simulated_s = 0;
    for (int run = 0; run < runs; ++run) {
      NoisyRunSettings s;
      s.R_p_ohm = 0;
      s.current_sigma_a = noise.current_sigma_a;
      s.pack_voltage_sigma_v = noise.pack_voltage_sigma_v;
      s.seed = 1'000'000 + static_cast<std::uint64_t>(run);
      ParasiticLoadDiagnoser d(settings);
      for (const NoisyRunSample& x : simulate_noisy_run(profile, {pack, pack}, s)) {
        if (d.update({x.time_s, x.battery_current_a, x.motor_current_a, x.voltage_v}).detected) {
          ++alarms;
          d.reset();  // count every alarm, not only the first of a run
        }
      }
      simulated_s += profile.end_s() + 0.1;
    }
    const double h = simulated_s / 3600;
    fmt::print("| {} | {:.0f} | {} | {:.2g} | {:.2g} |\n", noise.name, h, alarms, alarms / h,
               expected_false_alarms_per_hour(settings, std::sqrt(2.0) * noise.current_sigma_a, 0.1));
  }

  // The predicted rates above are too small to measure; check the formula they
  // come from on the same nominal runs with shorter debounce windows.
  fmt::print("\n| noise | T (A) | n | nominal hours | false alarms | per hour | predicted per hour |\n");
  fmt::print("|---|---|---|---|---|---|---|\n");
  const Noise& worst = noises.back();
  for (int n = 2; n <= 5; ++n) {
    const DetectorSettings loose{settings.threshold_a, n};
    const double loose_hours = std::min(hours, 100.0);
    const int runs = static_cast<int>(std::ceil(loose_hours * 3600 / profile.end_s()));
    long alarms = 0;
    double simulated_s = 0;
    for (int run = 0; run < runs; ++run) {
      NoisyRunSettings s;
      s.R_p_ohm = 0;
      s.current_sigma_a = worst.current_sigma_a;
      s.pack_voltage_sigma_v = worst.pack_voltage_sigma_v;
      s.seed = 2'000'000 + static_cast<std::uint64_t>(run);
      ParasiticLoadDiagnoser d(loose);
      for (const NoisyRunSample& x : simulate_noisy_run(profile, {pack, pack}, s)) {
        if (d.update({x.time_s, x.battery_current_a, x.motor_current_a, x.voltage_v}).detected) {
          ++alarms;
          d.reset();
        }
      }
      simulated_s += profile.end_s() + 0.1;
    }
    const double h = simulated_s / 3600;
    fmt::print("| {} | {} | {} | {:.0f} | {} | {:.3g} | {:.3g} |\n", worst.name, loose.threshold_a, n, h, alarms,
               alarms / h, expected_false_alarms_per_hour(loose, std::sqrt(2.0) * worst.current_sigma_a, 0.1));
  }
  // Loads that come and go: 5 ohm from 200 to 400 s, then 10 ohm from 550 to 650 s.
  fmt::print("\n| noise | two episodes | start delay mean / max (s) | end delay mean / max (s) | "
             "5 ohm error mean / max | 10 ohm error mean / max | R_p from r <= T |\n");
  fmt::print("|---|---|---|---|---|---|---|\n");
  for (const Noise& noise : noises) {
    Stats start_delay, end_delay, err5, err10;
    int two = 0;
    long below_threshold = 0;
    for (int seed = 1; seed <= seeds; ++seed) {
      NoisyRunSettings s;
      s.steps = {{200, 400, 5.0}, {550, 650, 10.0}};
      s.current_sigma_a = noise.current_sigma_a;
      s.pack_voltage_sigma_v = noise.pack_voltage_sigma_v;
      s.seed = 3'000'000 + static_cast<std::uint64_t>(seed);
      ParasiticLoadDiagnoser d(settings);
      for (const NoisyRunSample& x : simulate_noisy_run(profile, {pack, pack}, s)) {
        const DiagnosisSample out = d.update({x.time_s, x.battery_current_a, x.motor_current_a, x.voltage_v});
        if (std::isfinite(out.R_p_ohm) && !(out.i_p_a > settings.threshold_a)) ++below_threshold;
      }
      const auto& e = d.episodes();
      if (e.size() != 2 || !e[0].end_detection_time_s || !e[1].end_detection_time_s) continue;
      ++two;
      start_delay.values.push_back(e[0].detection_time_s - 200);
      start_delay.values.push_back(e[1].detection_time_s - 550);
      end_delay.values.push_back(*e[0].end_detection_time_s - 400);
      end_delay.values.push_back(*e[1].end_detection_time_s - 650);
      err5.values.push_back(100 * std::abs(e[0].R_p_median_ohm / 5.0 - 1));
      err10.values.push_back(100 * std::abs(e[1].R_p_median_ohm / 10.0 - 1));
    }
    fmt::print("| {} | {}/{} | {:.2f} / {:.2f} | {:.2f} / {:.2f} | {:.2f} % / {:.2f} % | {:.2f} % / {:.2f} % | {} |\n",
               noise.name, two, seeds, start_delay.mean(), start_delay.max(), end_delay.mean(), end_delay.max(),
               err5.mean(), err5.max(), err10.mean(), err10.max(), below_threshold);
  }

  // False ends: 10 ohm (the smallest load of interest) across the string for
  // the whole plan; every end alarm splits a present load. Predicted for white
  // noise at the true i_p's mean and minimum over the runs (3.4 A, at the
  // 34 V cut-off, would be the worst case).
  fmt::print("\n| noise | n | loaded hours | false ends | per hour | i_p mean / min (A) | predicted per hour at the mean / min |\n");
  fmt::print("|---|---|---|---|---|---|---|\n");
  const auto false_ends = [&](const Noise& noise, const DetectorSettings& det, double loaded_hours, std::uint64_t base) {
    const int runs = static_cast<int>(std::ceil(loaded_hours * 3600 / profile.end_s()));
    long ends = 0, samples = 0;
    double simulated_s = 0, i_p_sum_a = 0, i_p_min_a = INFINITY;
    for (int run = 0; run < runs; ++run) {
      NoisyRunSettings s;
      s.steps = {{0, 1e9, 10.0}};
      s.current_sigma_a = noise.current_sigma_a;
      s.pack_voltage_sigma_v = noise.pack_voltage_sigma_v;
      s.seed = base + static_cast<std::uint64_t>(run);
      ParasiticLoadDiagnoser d(det);
      bool was = false;
      for (const NoisyRunSample& x : simulate_noisy_run(profile, {pack, pack}, s)) {
        const bool now = d.update({x.time_s, x.battery_current_a, x.motor_current_a, x.voltage_v}).detected;
        if (was && !now) ++ends;
        was = now;
        i_p_sum_a += x.true_parasitic_current_a;
        i_p_min_a = std::min(i_p_min_a, x.true_parasitic_current_a);
        ++samples;
      }
      simulated_s += profile.end_s() + 0.1;
    }
    const double h = simulated_s / 3600;
    const double sigma_a = std::sqrt(2.0) * noise.current_sigma_a;
    const auto per_hour = [&](double mean_a) { return 3600.0 / (expected_samples_to_end(det, sigma_a, mean_a) * 0.1); };
    const double i_p_mean_a = i_p_sum_a / static_cast<double>(samples);
    fmt::print("| {} | {} | {:.0f} | {} | {:.3g} | {:.2f} / {:.2f} | {:.3g} / {:.3g} |\n", noise.name,
               det.consecutive_samples, h, ends, ends / h, i_p_mean_a, i_p_min_a, per_hour(i_p_mean_a),
               per_hour(i_p_min_a));
  };
  false_ends(noises.back(), settings, hours, 4'000'000);
  for (int n = 2; n <= 4; ++n) false_ends(noises.back(), {settings.threshold_a, n}, std::min(hours, 100.0), 5'000'000);
  return 0;
}
