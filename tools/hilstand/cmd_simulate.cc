// hilstand simulate: one battery along a current or power profile.

#include <fmt/format.h>

#include <memory>

#include "commands.h"
#include "data_args.h"
#include "data_check.h"
#include "common/table.h"
#include "common/input_file.h"
#include "model/battery_file.h"
#include "model/mwf_profile.h"
#include "model/simulate.h"
#include "model/validity.h"
#include "output.h"

namespace hilstand::cli {
namespace {

struct SimulateArgs {
  std::string battery_path;
  std::string profile_path;
  DataArgs data;
  double dt_s = 0;
  double soc0 = 1.0;
  std::optional<double> cutoff_v;
  std::string out_path;
  bool rk4 = false;
};

// The profile's current, or its power where it gives no current (src/data reads the file).
LoadProfile read_profile(const std::string& path, const DataArgs& args, const BatteryFile& battery) {
  data::Recording d = read_data(path, args);
  check_data(d, battery, datacheck::Use::kProfile, args);
  if (!d.current_a.empty()) {
    return profile_from_series(path, LoadProfile::Kind::kCurrent, d.time_s, d.current_a, d.lines);
  }
  if (!d.power_w.empty()) return profile_from_series(path, LoadProfile::Kind::kPower, d.time_s, d.power_w, d.lines);
  throw InputError(path, 0, "a profile needs a current or a power column (current_a, Current(A), power_w, ...)");
}

int run_simulate(const SimulateArgs& a) {
  const BatteryFile battery = load_battery_file(a.battery_path);
  LoadProfile profile;
  if (mwf::is_waveform_path(a.profile_path)) {
    // A Maccor waveform: its rows as currents along this battery (power rows at P / V).
    profile = load_waveform_profile(a.profile_path, read_file_bytes(a.profile_path), {battery.params}, a.soc0,
                                    a.dt_s > 0 ? a.dt_s : 0.1).profile;
    fmt::print(stderr, "{}: {}\n", a.profile_path, profile.waveform_conversion);
  } else {
    profile = read_profile(a.profile_path, a.data, battery);
  }
  require_valid(battery.params, a.battery_path, {largest_discharge_current_a(profile, battery.params)});
  SimulationOptions options;
  options.dt_s = a.dt_s > 0 ? a.dt_s : profile.nominal_step_s();
  options.soc0 = a.soc0;
  options.cutoff_v = a.cutoff_v;
  options.integrator = a.rk4 ? Integrator::kRk4 : Integrator::kEuler;
  const SimulationResult result = simulate(BatteryModel(battery.params), profile, options);
  Output out(a.out_path);
  CsvWriter csv(out.stream(), {"time_s", "current_a", "voltage_v", "soc"});
  for (const auto& s : result.samples) csv.row({s.time_s, s.current_a, s.voltage_v, s.soc});
  const auto& last = result.samples.back();
  if (result.reached_cutoff) {
    fmt::print(stderr, "reached the {:.3f} V cut-off at {:.2f} s, SOC {:.4f}\n", *a.cutoff_v, result.cutoff_time_s,
               last.soc);
  } else {
    fmt::print(stderr, "profile done at {:.2f} s: {:.3f} V, SOC {:.4f}\n", last.time_s, last.voltage_v, last.soc);
  }
  return kExitOk;
}

}  // namespace

void add_simulate(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<SimulateArgs>();
  CLI::App* cmd = app.add_subcommand("simulate", "Simulate one battery along a current or power profile");
  cmd->add_option("--battery", args->battery_path, "Battery parameter file (TOML)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--profile", args->profile_path,
                  "Profile: time and current (or power), e.g. time_s,current_a, or a lab's export (src/data reads "
                  "Maccor, Arbin, Battery Data Format, NASA playback; see --columns)")
      ->required()
      ->check(CLI::ExistingFile);
  add_data_options(cmd, args->data);
  cmd->add_option("--dt", args->dt_s, "Integration step in s (default: the profile's sample spacing)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--soc0", args->soc0, "Initial state of charge, 0..1")->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--cutoff-v", args->cutoff_v, "Stop when the terminal voltage reaches this (V)");
  cmd->add_flag("--rk4", args->rk4, "Integrate with RK4 instead of forward Euler");
  cmd->add_option("--out", args->out_path, "Output CSV (default: standard output)");
  cmd->callback([args, &exit_code] { exit_code = run_simulate(*args); });
}

}  // namespace hilstand::cli
