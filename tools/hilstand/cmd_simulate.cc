// hilstand simulate: one battery along a current or power profile, or through
// a Maccor procedure (a dry run: the procedure tried before it meets a cell).

#include <fmt/format.h>

#include <memory>

#include "commands.h"
#include "common/packs.h"
#include "experiments/string_cell.h"
#include "model/battery_string.h"
#include "maccor/execution.h"
#include "maccor/procedure_check.h"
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
  std::string procedure_path;
  double max_time_s = 30 * 86400.0;
  DataArgs data;
  double dt_s = 0;
  double soc0 = 1.0;
  std::size_t packs = 1;  // a procedure: packs of the battery in series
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

// The largest discharge current a procedure sets, in amperes (for the battery's validity check).
std::optional<double> largest_discharge(const maccor::ProcedureFile& p, const maccor::ChannelLimits& limits) {
  std::vector<double> currents;
  for (const maccor::Step& s : p.steps) {
    if (s.type != maccor::StepType::kDischarge) continue;
    if (s.mode == maccor::StepMode::kCurrent && s.value) {
      if (auto a = maccor::amperes(*s.value, limits)) currents.push_back(*a);
    }
    if (s.current_limit) {
      if (auto a = maccor::amperes(*s.current_limit, limits)) currents.push_back(*a);
    }
  }
  return largest_discharge_current_a(currents);
}

// The end entries that never fired, but the channel-safety ones (which a
// sound run never fires), and how many of those there were.
std::string ended_by_list(const maccor::ProcedureFile& p, const maccor::Execution& run) {
  std::string out;
  int safety = 0;
  for (const auto& e : run.ends_never_fired) {
    const maccor::EndEntry& end = p.steps[static_cast<std::size_t>(e.step - 1)].ends[e.entry];
    if (end.channel_safety) {
      ++safety;
      continue;
    }
    out += fmt::format("  step {}: {}\n", e.step, maccor::describe_end(end));
  }
  if (out.empty() && safety == 0) return out;
  return fmt::format("end entries that never fired{}:\n{}",
                     safety ? fmt::format(" (besides {} channel-safety ends)", safety) : "",
                     out.empty() ? "  none\n" : out);
}

// The dry run: every executed step, the whole test, what never ran or fired.
int run_procedure(const SimulateArgs& a, const BatteryFile& battery) {
  const maccor::ReadProcedure read = maccor::read_procedure(a.procedure_path);
  if (!read.ok()) {
    for (const auto& d : read.problems) fmt::print(stderr, "{}\n", d.format());
    fmt::print(stderr, "{}: {} problem(s) reading the procedure; nothing was simulated\n", a.procedure_path,
               read.problems.size());
    return kExitBadInput;
  }
  const maccor::ProcedureFile& proc = *read.procedure;
  maccor::ExecutionOptions options;
  options.dt_s = a.dt_s > 0 ? a.dt_s : 0.1;
  options.capacity_ah = battery.params.C_max_c / 3600.0;
  options.max_test_time_s = a.max_time_s;
  const std::vector<std::string> refused = maccor::unsupported(proc, options);
  if (!refused.empty()) {
    for (const auto& r : refused) fmt::print(stderr, "{}: {}\n", a.procedure_path, r);
    fmt::print(stderr, "{}: {} step(s) cannot be simulated; nothing was\n", a.procedure_path, refused.size());
    return kExitBadInput;
  }
  maccor::ChannelLimits limits;
  limits.capacity_ah = options.capacity_ah;
  require_valid(battery.params, a.battery_path, {largest_discharge(proc, limits)});
  experiments::StringCell cell(BatteryString(std::vector<BatteryParams>(a.packs, battery.params), a.soc0));
  const maccor::Execution run = maccor::execute(proc, cell, options);

  fmt::print("{}: {} on {}{} (capacity {:.4g} Ah, from SOC {}), time step {} s\n\n", a.procedure_path,
             proc.steps.size() == 1 ? "1 step" : fmt::format("{} steps", proc.steps.size()), a.battery_path,
             a.packs == 1 ? "" : fmt::format(", {} packs in series", a.packs), options.capacity_ah, a.soc0,
             options.dt_s);
  fmt::print("{:>4} {:>5} {:>10} {:>10}  {:<36} {:>10} {:>10} {:>8} {:>7}\n", "step", "cycle", "start s", "end s",
             "ended by", "charge Ah", "energy Wh", "end V", "end SOC");
  for (const auto& s : run.steps) {
    fmt::print("{:>4} {:>5} {:>10.1f} {:>10.1f}  {:<36} {:>10.4f} {:>10.4f} {:>8.4f} {:>7.4f}\n", s.step, s.cycle,
               s.start_s, s.end_s, s.ended_by, s.charge_ah, s.energy_wh, s.end_voltage_v, s.end_soc);
  }
  fmt::print("\n{}: {:.1f} s ({:.2f} h) of test time, final SOC {:.4f}; {} step(s) executed, {} record(s)\n",
             run.reached_end ? "reached End" : run.stopped, run.duration_s, run.duration_s / 3600.0, run.final_soc,
             run.steps.size(), run.records.size());
  if (!run.never_ran.empty()) {
    std::string steps;
    for (int n : run.never_ran) steps += fmt::format("{}{}", steps.empty() ? "" : ", ", n);
    fmt::print("steps that never ran: {}\n", steps);
  }
  fmt::print("{}", ended_by_list(proc, run));
  if (!a.out_path.empty()) {
    Output out(a.out_path);
    CsvWriter csv(out.stream(), {"time_s", "step_time_s", "step", "cycle", "current_a", "voltage_v", "charge_ah",
                                 "energy_wh"});
    for (const auto& r : run.records) {
      csv.row({r.test_time_s, r.step_time_s, static_cast<double>(r.step), static_cast<double>(r.cycle), r.current_a,
               r.voltage_v, r.charge_ah, r.energy_wh});
    }
  }
  return run.reached_end ? kExitOk : kExitFailure;
}

int run_simulate(const SimulateArgs& a) {
  const BatteryFile battery = load_battery_file(a.battery_path);
  if (!a.procedure_path.empty()) return run_procedure(a, battery);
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
  CLI::App* cmd =
      app.add_subcommand("simulate", "Simulate one battery along a current or power profile, or through a Maccor procedure");
  cmd->add_option("--battery", args->battery_path, "Battery parameter file (TOML)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--profile", args->profile_path,
                  "Profile: time and current (or power), e.g. time_s,current_a, or a lab's export (src/data reads "
                  "Maccor, Arbin, Battery Data Format, NASA playback; see --columns)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--procedure", args->procedure_path,
                  "A Maccor procedure (.000) to run step by step on the battery: a dry run of what the tester "
                  "would do (--out writes its data records)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--max-time", args->max_time_s, "A procedure: stop after this much test time, s (default 30 days)")
      ->check(CLI::PositiveNumber);
  add_data_options(cmd, args->data);
  cmd->add_option("--dt", args->dt_s, "Integration step in s (default: the profile's sample spacing)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--soc0", args->soc0, "Initial state of charge, 0..1")->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--packs", args->packs, "A procedure: this many packs of the battery in series (default 1)")
      ->check(CLI::Range(std::size_t{1}, kMaxPacksPerString));
  cmd->add_option("--cutoff-v", args->cutoff_v, "Stop when the terminal voltage reaches this (V)");
  cmd->add_flag("--rk4", args->rk4, "Integrate with RK4 instead of forward Euler");
  cmd->add_option("--out", args->out_path, "Output CSV (default: standard output)");
  cmd->callback([args, &exit_code] {
    if (args->profile_path.empty() == args->procedure_path.empty()) {
      throw CLI::ValidationError("simulate", "give one of --profile FILE or --procedure PROC.000");
    }
    exit_code = run_simulate(*args);
  });
}

}  // namespace hilstand::cli
