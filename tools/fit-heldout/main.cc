// build/bin/hilstand-fit-heldout: the held-out figures of src/fit/README.md.
// Fits NASA's real 18650 cell on part of its playback discharge and predicts
// the rest, and fits simulated discharges at one load and predicts others.

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <string>

#include "data/recording.h"
#include "fit/fit.h"
#include "fit/held_out.h"
#include "model/battery_file.h"

namespace {

using namespace hilstand;

bool g_verbose = false;

void print_case(const fit::HeldOutCase& c, double seconds) {
  if (g_verbose) {
    for (const auto& p : c.result.params) {
      fmt::print("    {:<7} {:>12.6g} -> {:>12.6g} +- {:<10.3g} {}\n", fit::param_name(p.param), p.start, p.fitted,
                 p.sigma, p.identifiable ? "" : p.why);
    }
  }
  fmt::print("  {}\n    fit RMSE {:.1f} mV on {} rows; held-out RMSE {:.1f} mV on {} rows ({} iterations, {}, {:.1f} s)\n",
             c.how, 1e3 * c.fit_rmse_v, c.fitted_rows, 1e3 * c.held_out_rmse_v, c.held_out_rows,
             c.result.solver.iterations, c.result.solver.termination, seconds);
}

template <typename F>
fit::HeldOutCase timed(F&& f) {
  const auto t0 = std::chrono::steady_clock::now();
  fit::HeldOutCase c = f();
  print_case(c, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  return c;
}

std::string free_names(const std::vector<fit::Param>& free) {
  if (free.size() == fit::kParamCount) return "all";
  std::string s;
  for (auto p : free) s += (s.empty() ? "" : ",") + std::string(fit::param_name(p));
  return s.empty() ? "(none: initial SOC only)" : s;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"hilstand-fit-heldout: held-out RMSE of hilstand fit on the NASA cell and on simulated discharges"};
  std::string root = HILSTAND_SOURCE_DIR;
  // The chemistry case (every parameter), and the open-circuit curve with the
  // resistances (q_max, C_max, the time constants and R_self held), which
  // generalizes better on this file (src/fit/README.md).
  std::vector<std::string> free_sets = {"all", "C_b0,C_b1,C_b2,C_b3,R_s,R_cp0,R_cp1"};
  bool skip_simulated = false;
  // NASA's playback discharge is public data kept out of the repository: nasa/GSAP,
  // example/data/PlaybackScn2Constant.txt (NASA Open Source Agreement 1.3).
  std::string data_path;
  app.add_option("--source-dir", root, "The hilstand source tree (default: the one this was built from)");
  app.add_option("--data", data_path, "NASA's playback discharge PlaybackScn2Constant.txt (nasa/GSAP, "
                                      "example/data/; not in this repository)")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--free", free_sets, "Parameter sets to fit, each all or a comma-separated list (default: all, and "
                                      "C_b0,C_b1,C_b2,C_b3,R_s,R_cp0,R_cp1)");
  app.add_flag("--real-only", skip_simulated, "Only the NASA cell");
  app.add_flag("--verbose", g_verbose, "Print each case's fitted parameters");
  CLI11_PARSE(app, argc, argv);

  const std::string cell_path = root + "/profiles/batteries/nasa-18650-cell.toml";
  const BatteryParams start = load_battery_file(cell_path).params;
  data::Recording rec = data::read_recording(data_path);
  fit::DataSet real;
  real.name = "PlaybackScn2Constant";
  real.source = data_path;
  real.time_s = rec.time_s;
  real.current_a = data::current_or_from_power(rec);
  real.voltage_v = rec.voltage_v;  // initial SOC unknown: fitted

  fit::FitOptions soc_only;
  soc_only.free = {};
  fmt::print("NASA 18650 cell, {} ({} rows at 1 Hz, 8 W constant power), start {}; initial SOC fitted\n", data_path,
             real.time_s.size(), cell_path);
  {
    fit::DataSet whole = real;
    whole.initial_soc = 1.0;
    const auto v = fit::simulate_voltage(start, whole.time_s, whole.current_a, fit::initial_state(start, whole));
    double worst = 0;
    for (std::size_t k = 0; k < v.size(); ++k) worst = std::max(worst, std::abs(v[k] - whole.voltage_v[k]));
    fmt::print("the start from SOC 1 over the whole file: RMSE {:.1f} mV, worst {:.0f} mV\n",
               1e3 * fit::rmse_v(v, whole.voltage_v), 1e3 * worst);
  }
  fmt::print("baseline, the start's parameters (initial SOC fitted on the same rows):\n");
  timed([&] { return fit::hold_out_tail(real, start, soc_only, 0.6); });
  timed([&] { return fit::hold_out_alternate_blocks(real, start, soc_only, 10); });
  timed([&] { return fit::hold_out_alternate_blocks(real, start, soc_only, 4); });
  for (const auto& free : free_sets) {
    fit::FitOptions options;
    options.free = fit::parse_free_list(free);
    fmt::print("fitted, free {}:\n", free_names(options.free));
    timed([&] { return fit::hold_out_tail(real, start, options, 0.6); });
    timed([&] { return fit::hold_out_alternate_blocks(real, start, options, 10); });
    timed([&] { return fit::hold_out_alternate_blocks(real, start, options, 4); });
  }
  if (skip_simulated) return 0;

  // A "true" cell unlike the file in most parameters; the fit starts from the file.
  BatteryParams truth = start;
  truth.q_max_c *= 0.97;
  truth.C_b1_f *= 1.02;
  truth.C_b3_f *= 1.15;
  truth.R_s_ohm *= 1.3;
  truth.C_s_f *= 0.8;
  truth.R_cp0_ohm *= 0.8;
  truth.R_cp1_ohm *= 1.2;
  truth.C_cp0_f *= 1.4;
  const double noise_v = 0.005, noise_a = 0.005;
  auto constant = [](double a) { return [a](double) { return a; }; };
  auto pulses = [](double t) { return std::fmod(t, 90.0) < 30.0 ? 3.0 : 0.5; };
  const fit::DataSet c1 = fit::simulated_discharge("constant 1 A", truth, constant(1.0), 1.0, 3.2, 20000, 1.0, noise_v, noise_a, 1);
  const fit::DataSet c2 = fit::simulated_discharge("constant 2 A", truth, constant(2.0), 1.0, 3.2, 20000, 1.0, noise_v, noise_a, 2);
  const fit::DataSet p3 = fit::simulated_discharge("pulses 3 A / 0.5 A", truth, pulses, 1.0, 3.2, 20000, 1.0, noise_v, noise_a, 3);
  fmt::print("\nsimulated 18650 cell (the file's parameters changed by 2..40 %; noise {} mV, {} mA), 1 Hz to 3.2 V, "
             "start {}:\n",
             1e3 * noise_v, 1e3 * noise_a, cell_path);
  fmt::print("baseline, the start's parameters:\n");
  timed([&] { return fit::hold_out_sets({p3}, {c1, c2}, start, soc_only); });
  for (const auto& free : free_sets) {
    fit::FitOptions options;
    options.free = fit::parse_free_list(free);
    fmt::print("fitted, free {}:\n", free_names(options.free));
    timed([&] { return fit::hold_out_sets({p3}, {c1, c2}, start, options); });
    timed([&] { return fit::hold_out_sets({c2}, {c1, p3}, start, options); });
    timed([&] { return fit::hold_out_sets({c1, p3}, {c2}, start, options); });
  }
  return 0;
}
