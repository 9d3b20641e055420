// hilstand prognose: the online prognoser (estimation every sample, diagnosis,
// prediction every interval) over a recorded run.

#include <fmt/format.h>

#include <memory>
#include <optional>
#include <string>

#include "commands.h"
#include "data_args.h"
#include "data_check.h"
#include "common/error.h"
#include "demand/flight_plan.h"
#include "demand/power_demand.h"
#include "model/battery_file.h"
#include "model/validity.h"
#include "output.h"
#include "prognosis/recorded_run.h"

namespace hilstand::cli {
namespace {

struct PrognoseArgs {
  std::string battery_path;
  std::string plan_path;
  std::string data_path;
  DataArgs data;
  std::string out_path;
  std::string string_name = "b12";
  double interval_s = 30.0;
  std::optional<double> bound;
  double threshold_a = DetectorSettings{}.threshold_a;
  double soc0 = 1.0;
  double soc0_std = 0.02;
  std::size_t samples = CompletionOptions{}.samples;
};

int run_prognose(const PrognoseArgs& a) {
  const BatteryFile battery = load_battery_file(a.battery_path);
  const FlightPlan plan = load_flight_plan(a.plan_path);
  const auto id = parse_battery_string_id(a.string_name);
  if (!id) throw InputError(fmt::format("--string {}: expected b12 or b34", a.string_name));
  data::Recording data = read_data(a.data_path, a.data);
  check_data(data, battery, datacheck::Use::kPackVoltages, a.data);
  const RecordedRun run = recorded_run_from(std::move(data));
  for (const auto& n : run.notes) fmt::print(stderr, "  {}\n", n);

  PrognoserSettings s;
  s.prediction_interval_s = a.interval_s;
  s.load_bound_fraction = a.bound;
  s.detector.threshold_a = a.threshold_a;
  s.initial_soc = a.soc0;
  s.initial_soc_std = a.soc0_std;
  s.completion.samples = a.samples;
  // One parameter set for every pack: the file says what the packs share.
  const std::vector<BatteryParams> packs(run.pack_count(), battery.params);
  const std::vector<PrognosisReport> reports =
      prognose_run(run, packs, sample_power_demand(plan, *id), s, [&](std::size_t k, const PrognoserOutput& out) {
        for (const auto& e : out.packs) check_soc(e.soc, out.time_s, run.lines[k], a.data_path, battery, a.data);
      });

  Output out(a.out_path);
  write_prognosis_csv(out.stream(), reports);
  if (!reports.empty()) {
    const PrognosisReport& last = reports.back();
    fmt::print(stderr, "{} predictions over {} samples ({} packs); last at {:.1f} s: {}, SOC at end {:.3f} [{:.3f}, {:.3f}], "
               "P(complete) {:.3f}, parasitic {}\n",
               reports.size(), run.samples.size(), run.pack_count(), last.time_s, to_string(last.bounds.verdict),
               last.bounds.soc_at_end.median, last.bounds.soc_at_end.min, last.bounds.soc_at_end.max, last.probability,
               last.detected ? fmt::format("{:.3f} ohm", last.R_p_ohm) : std::string("none"));
  } else {
    fmt::print(stderr, "no prediction: the run has no sample inside the plan (0 to {:.1f} s)\n", plan.duration_s());
  }
  return kExitOk;
}

}  // namespace

void add_prognose(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<PrognoseArgs>();
  CLI::App* cmd = app.add_subcommand(
      "prognose", "Online prognoser over a recorded run: SOC (UKF) every sample, parasitic-load diagnosis, "
                  "end-of-mission prediction every interval");
  cmd->add_option("--battery", args->battery_path, "Battery parameter file (TOML), one set for every pack")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--plan", args->plan_path, "Flight plan (TOML)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--data", args->data_path,
                  "Recorded run: time_s,battery_current_a,motor_current_a,pack1_voltage_v,...,packN_voltage_v "
                  "(currents over the interval ending at the row), or a lab's export with one current and one "
                  "voltage (src/data reads Maccor, Arbin, Battery Data Format, NASA playback; see --columns)")
      ->required()
      ->check(CLI::ExistingFile);
  add_data_options(cmd, args->data);
  cmd->add_option("--out", args->out_path, "Output CSV, one row per prediction (default: standard output)");
  cmd->add_option("--string", args->string_name, "Battery string of the plan: b12 (default) or b34");
  cmd->add_option("--interval", args->interval_s, "Seconds between predictions (default 30)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--bound", args->bound, "Load bound fraction, +- of the median demand (default: the plan's, 0.30)")
      ->check(CLI::Range(0.0, 0.99));
  cmd->add_option("--threshold", args->threshold_a, "Parasitic-load detection threshold on i* - i_m*, A (default 1.7)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--soc0", args->soc0, "SOC of the packs at the start (default 1)")->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--soc0-std", args->soc0_std, "1-sigma of the initial SOC (default 0.02: a known full charge)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--samples", args->samples,
                  "Monte Carlo samples of the completion probability (default 2500: +-1 %; 0: none)");
  cmd->callback([args, &exit_code] { exit_code = run_prognose(*args); });
}

}  // namespace hilstand::cli
