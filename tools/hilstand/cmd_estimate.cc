// hilstand estimate: the pack SOC estimator (UKF) over a recorded run.

#include <fmt/format.h>

#include <cmath>
#include <memory>
#include <optional>

#include "commands.h"
#include "common/error.h"
#include "common/table.h"
#include "data_args.h"
#include "data_check.h"
#include "estimation/pack_estimator.h"
#include "model/battery_file.h"
#include "model/validity.h"
#include "output.h"

namespace hilstand::cli {
namespace {

struct EstimateArgs {
  std::string battery_path;
  std::string data_path;
  DataArgs data;
  std::string out_path;
  double soc0 = 1.0;
  std::optional<double> voltage_noise_v;
  std::optional<double> initial_soc_std;
  bool current_applies_forward = false;
};

// The recorded samples (src/data reads any format it knows): the current, or
// power / voltage; the voltage, or the one pack's.
struct Recording {
  std::vector<PackSample> samples;
  std::vector<std::int64_t> lines;
};

Recording read_recording(const std::string& path, const DataArgs& args, const BatteryFile& battery) {
  data::Recording d = read_data(path, args);
  check_data(d, battery, datacheck::Use::kVoltage, args);
  const std::vector<double> current = data::current_or_from_power(d);
  const std::vector<double>* voltage = &d.voltage_v;
  if (voltage->empty()) {
    if (d.pack_voltage_v.size() != 1) {
      throw InputError(path, 0,
                       d.pack_voltage_v.empty()
                           ? std::string("no voltage column; name one with --columns voltage=NAME")
                           : fmt::format("{} pack voltages and no string voltage: estimate one pack with --columns "
                                         "voltage=NAME",
                                         d.pack_voltage_v.size()));
    }
    voltage = &d.pack_voltage_v[0];
  }
  Recording r;
  r.samples.reserve(d.size());
  for (std::size_t k = 0; k < d.size(); ++k) r.samples.push_back({d.time_s[k], current[k], (*voltage)[k]});
  r.lines = d.lines;
  return r;
}

int run_estimate(const EstimateArgs& a) {
  const BatteryFile battery = load_battery_file(a.battery_path);
  Recording rec = read_recording(a.data_path, a.data, battery);
  // A profile written by `hilstand simulate` holds each row's current until the
  // next row; the estimator wants the current over the interval ending at the row.
  if (a.current_applies_forward) {
    for (std::size_t k = rec.samples.size(); k-- > 1;) rec.samples[k].current_a = rec.samples[k - 1].current_a;
  }
  PackEstimatorSettings settings = default_pack_settings(battery.params);
  if (a.voltage_noise_v) settings.voltage_noise_v = *a.voltage_noise_v;
  if (a.initial_soc_std) settings.initial_soc_std = *a.initial_soc_std;
  PackEstimator est(battery.params, a.soc0, settings);
  std::vector<PackEstimate> estimates;  // all first: an SOC the pack cannot have stops the command
  for (std::size_t k = 0; k < rec.samples.size(); ++k) {
    estimates.push_back(est.step(rec.samples[k]));
    check_soc(estimates.back().soc, estimates.back().time_s, rec.lines[k], a.data_path, battery, a.data);
  }
  Output out(a.out_path);
  CsvWriter csv(out.stream(), {"time_s", "current_a", "voltage_v", "voltage_est_v", "soc", "soc_std",
                               "innovation_v", "nis", "skipped"});
  double sum_sq = 0;
  std::size_t fused = 0;
  PackEstimate e;
  for (std::size_t k = 0; k < rec.samples.size(); ++k) {
    const PackSample& s = rec.samples[k];
    e = estimates[k];
    csv.row({e.time_s, s.current_a, s.voltage_v, e.voltage_est_v, e.soc, e.soc_std, e.innovation_v, e.nis,
             e.fused ? 0.0 : 1.0});
    if (e.fused) {
      sum_sq += e.innovation_v * e.innovation_v;
      ++fused;
    }
  }
  const double rmse_v = fused > 0 ? std::sqrt(sum_sq / static_cast<double>(fused)) : std::nan("");
  fmt::print(stderr,
             "estimated {} samples to {:.2f} s: final SOC {:.4f} +- {:.4f}, innovation RMSE {:.4f} V, "
             "skipped {} (NaN {}, gate {}), covariance repairs {}\n",
             rec.samples.size(), e.time_s, e.soc, e.soc_std, rmse_v, e.counters.skipped(), e.counters.skipped_nan,
             e.counters.skipped_gate, e.counters.cholesky_repairs);
  return kExitOk;
}

}  // namespace

void add_estimate(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<EstimateArgs>();
  CLI::App* cmd = app.add_subcommand("estimate", "Estimate state of charge (UKF) over a recorded current/voltage run");
  cmd->add_option("--battery", args->battery_path, "Battery parameter file (TOML)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--data", args->data_path,
                  "Recorded data: hilstand's time_s,current_a,voltage_v, a Maccor, Arbin or Battery Data Format export, "
                  "or NASA playback (columns found by name, units from the header; see --columns)")
      ->required()
      ->check(CLI::ExistingFile);
  add_data_options(cmd, args->data);
  cmd->add_option("--out", args->out_path, "Output CSV (default: standard output)");
  cmd->add_option("--soc0", args->soc0, "Initial SOC guess, 0..1 (default 1; its 1-sigma is --soc0-std)")
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--soc0-std", args->initial_soc_std, "1-sigma of the initial SOC guess (default 0.25)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--voltage-noise-v", args->voltage_noise_v,
                  "1-sigma voltage measurement noise in V (default 0.25 % of the full-charge OCV)")
      ->check(CLI::PositiveNumber);
  cmd->add_flag("--current-applies-forward", args->current_applies_forward,
                "Each row's current flowed until the next row (hilstand simulate output), not over the interval "
                "ending at the row (a logger's convention, the default)");
  cmd->callback([args, &exit_code] { exit_code = run_estimate(*args); });
}

}  // namespace hilstand::cli
