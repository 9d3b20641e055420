#include "run_inputs/run_inputs.h"

#include <fmt/format.h>

#include <filesystem>

#include "common/error.h"
#include "common/table.h"
#include "demand/recorded_demand.h"
#include "model/battery_file.h"
#include "model/load_profile.h"

namespace hilstand::run_inputs {

namespace fs = std::filesystem;

std::string find_file(const std::string& path, const std::string& fallback_dir, std::string_view what) {
  std::error_code ec;
  if (fs::exists(path, ec)) return path;
  if (fs::path(path).is_relative() && !fallback_dir.empty()) {
    const fs::path beside = fs::path(fallback_dir) / path;
    if (fs::exists(beside, ec)) return beside.lexically_normal().string();
  }
  throw InputError(path, 0,
                   fmt::format("the run's {} is not here (nor beside the database, in '{}'); run from the directory "
                               "the run was made in, or give it in the prognoser file",
                               what, fallback_dir.empty() ? "." : fallback_dir));
}

RunFiles::RunFiles(std::vector<InputFile> stored, std::string fallback_dir)
    : stored_(std::move(stored)), fallback_dir_(std::move(fallback_dir)) {}

std::string RunFiles::read(InputRole role, const std::string& path, std::string_view what) const {
  if (const InputFile* f = find_input(stored_, role, path)) return f->content;
  std::string found;
  try {
    found = find_file(path, fallback_dir_, what);
  } catch (const InputError& e) {
    if (stored_.empty()) {
      throw InputError(path, 0,
                       fmt::format("{} (the run was recorded before schema version 7, so the database holds no copy "
                                   "of its files)",
                                   e.what()));
    }
    throw InputError(path, 0,
                     fmt::format("the run's {} is not among the files stored with it (role {}), nor on this machine; "
                                 "give it in the prognoser file",
                                 what, to_string(role)));
  }
  return read_file_bytes(found);
}

std::vector<BatteryParams> pack_params(const records::RunRecord& r, const RunFiles& files) {
  std::vector<BatteryParams> packs;
  for (const records::RunRecordPack& p : r.packs) {
    const BatteryFile file = parse_battery_file(
        p.battery_path, files.read(InputRole::kBattery, p.battery_path, "battery file"),
        [&](const std::string& cell) { return files.read(InputRole::kBattery, cell, "battery cell file"); });
    packs.push_back(apply_overrides(file.params, PackOverrides{p.q_max_c, p.R_s_ohm}));
  }
  return packs;
}

RunInputs inputs_of(const records::RunRecord& r, const RunFiles& files) {
  std::vector<BatteryParams> packs = pack_params(r, files);
  const double bounds = r.prognoser.load_bound_fraction;
  if (!r.recorded_demand_path.empty()) {
    const LoadProfile recorded = profile_from_table(parse_numeric_table(
        files.read(InputRole::kRecordedDemand, r.recorded_demand_path, "recorded demand"), r.recorded_demand_path));
    PowerDemand demand = recorded_power_demand(recorded, packs, r.initial_soc, bounds, bounds);
    return {std::move(packs), std::move(demand)};
  }
  if (r.flight_plan_path.empty()) return {std::move(packs), no_demand(bounds)};
  const FlightPlan plan = parse_flight_plan(
      r.flight_plan_path, files.read(InputRole::kFlightPlan, r.flight_plan_path, "flight plan"),
      [&](const std::string& aircraft) { return files.read(InputRole::kAircraft, aircraft, "aircraft file"); });
  return {std::move(packs), string_demand(plan, bounds)};
}

PowerDemand string_demand(const FlightPlan& plan, double load_bound_fraction) {
  DemandOptions options;
  options.lower_fraction = load_bound_fraction;
  options.upper_fraction = load_bound_fraction;
  return sample_power_demand(plan, BatteryStringId::kB12, options);
}

PowerDemand no_demand(double load_bound_fraction) {
  return PowerDemand({0.0, 0.0}, 0.1, load_bound_fraction, load_bound_fraction);
}

}  // namespace hilstand::run_inputs
