// hilstand profile: the 10 Hz cycler current profile of one battery string
// along a flight plan (paper Section 4; i = P / V_string at each step).

#include <fmt/format.h>

#include <memory>

#include "commands.h"
#include "common/error.h"
#include "common/table.h"
#include "demand/current_profile.h"
#include "demand/flight_plan.h"
#include "demand/power_demand.h"
#include "model/battery_file.h"
#include "output.h"

namespace hilstand::cli {
namespace {

struct ProfileArgs {
  std::string plan_path;
  std::string battery_path;
  std::string string_name = "b12";
  std::string demand_case = "median";
  std::string out_path;
  double soc0 = 1.0;
  double dt_s = 0.1;
  int packs = 2;
};

int run_profile(const ProfileArgs& a) {
  const FlightPlan plan = load_flight_plan(a.plan_path);
  const BatteryFile battery = load_battery_file(a.battery_path);
  const auto id = parse_battery_string_id(a.string_name);
  if (!id) throw InputError(fmt::format("--string {}: expected b12 or b34", a.string_name));
  CurrentProfileOptions options;
  options.soc0 = a.soc0;
  if (a.demand_case == "lower") {
    options.demand_case = DemandCase::kLower;
  } else if (a.demand_case == "upper") {
    options.demand_case = DemandCase::kUpper;
  } else if (a.demand_case != "median") {
    throw InputError(fmt::format("--case {}: expected median, lower or upper", a.demand_case));
  }
  DemandOptions demand_options;
  demand_options.dt_s = a.dt_s;
  const PowerDemand demand = sample_power_demand(plan, *id, demand_options);
  const CurrentProfile result =
      derive_current_profile(demand, std::vector<BatteryParams>(static_cast<std::size_t>(a.packs), battery.params), options);
  Output out(a.out_path);
  write_current_profile_csv(out.stream(), result.profile);
  fmt::print(stderr,
             "{}, string {}: {} samples over {:.1f} s, {:.1f} Wh, {:.2f} Ah; lowest pack voltage {:.3f} V, "
             "lowest pack SOC at the end {:.4f}\n",
             plan.name, battery_string_name(*id), result.profile.time_s.size(), demand.end_s(),
             demand.energy_wh(options.demand_case), result.charge_ah, result.min_pack_voltage_v, result.final_min_soc);
  return kExitOk;
}

}  // namespace

void add_profile(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<ProfileArgs>();
  CLI::App* cmd = app.add_subcommand("profile", "Derive a string's current profile from a flight plan");
  cmd->add_option("--plan", args->plan_path, "Flight plan (TOML, profiles/flightplans/)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--battery", args->battery_path, "Pack parameter file (TOML); every pack of the string uses it")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--string", args->string_name, "Battery string: b12 (default) or b34");
  cmd->add_option("--case", args->demand_case, "Demand: median (default), lower or upper bound");
  cmd->add_option("--packs", args->packs, "Packs in series in the string (default 2)")->check(CLI::PositiveNumber);
  cmd->add_option("--soc0", args->soc0, "Initial state of charge of every pack, 0..1")->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--dt", args->dt_s, "Sample step in s (default 0.1: 10 Hz)")->check(CLI::PositiveNumber);
  cmd->add_option("--out", args->out_path, "Output CSV time_s,current_a (default: standard output)");
  cmd->callback([args, &exit_code] { exit_code = run_profile(*args); });
}

}  // namespace hilstand::cli
