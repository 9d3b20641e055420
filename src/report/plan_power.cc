// Fig. 6, the flight plan's predicted power (plan_power.h).

#include "report/plan_power.h"

#include <fmt/format.h>

#include <filesystem>
#include <cmath>
#include <limits>

#include "common/error.h"
#include "common/input_file.h"
#include "demand/flight_plan.h"
#include "records/run_record.h"
#include "run_inputs/run_inputs.h"
#include "report/run_power.h"

namespace hilstand::report {

std::optional<records::RunRecord> stored_record(const RunInfo& info) {
  try {
    return records::read_run_record(info.settings_json, fmt::format("run {}", info.id));
  } catch (const InputError&) {
    return std::nullopt;
  }
}

const PowerDemand* PlanCache::get(const RunInfo& info, const std::string& path, std::string& why_not) {
  const InputFile* stored = find_input(info.inputs, InputRole::kFlightPlan, path);
  if (stored == nullptr) {
    const PowerDemand* demand = get(path, why_not);
    if (demand == nullptr && info.inputs.empty()) {
      why_not += "; the run was recorded before schema version 7, so the database holds no copy of its flight plan: "
                 "run the report from the directory the run was made in, or give the plan with --flight-plan";
    }
    return demand;
  }
  // Keyed by the content too: two runs may have used different plans under one path.
  const std::string key = fmt::format("stored {}\n{}", path, stored->content);
  if (auto it = cache_.find(key); it != cache_.end()) {
    why_not = it->second.second;
    return it->second.first.get();
  }
  std::unique_ptr<PowerDemand> demand;
  std::string error;
  try {
    const FlightPlan plan = parse_flight_plan(path, stored->content, [&](const std::string& aircraft) {
      const InputFile* f = find_input(info.inputs, InputRole::kAircraft, aircraft);
      if (f == nullptr) throw InputError(aircraft, 0, "the aircraft file is not among the files stored with the run");
      return f->content;
    });
    demand = std::make_unique<PowerDemand>(sample_power_demand(plan, BatteryStringId::kB12));
  } catch (const std::exception& e) {
    error = e.what();
  }
  auto& slot = cache_[key];
  slot = {std::move(demand), error};
  why_not = error;
  return slot.first.get();
}

const PowerDemand* PlanCache::get(const std::string& path, std::string& why_not) {
  if (auto it = cache_.find(path); it != cache_.end()) {
    why_not = it->second.second;
    return it->second.first.get();
  }
  std::unique_ptr<PowerDemand> demand;
  std::string error;
  try {
    demand = std::make_unique<PowerDemand>(sample_power_demand(load_flight_plan(path), BatteryStringId::kB12));
  } catch (const std::exception& e) {
    error = e.what();
  }
  auto& slot = cache_[path];
  slot = {std::move(demand), error};
  why_not = error;
  return slot.first.get();
}

std::optional<std::string> run_recorded_demand(const RunInfo& info) {
  const std::optional<records::RunRecord> r = stored_record(info);
  if (!r || r->recorded_demand_path.empty()) return std::nullopt;
  return r->recorded_demand_path;
}

const PowerDemand* PlanCache::get_recorded(const RunInfo& info, std::string& why_not) {
  if (auto it = recorded_.find(info.id); it != recorded_.end()) return it->second.get();
  try {
    // As the run's own analysis made it (run_inputs/run_inputs.h), from its
    // record and the files stored with it, looked for beside the experiment as well.
    const std::string where = fmt::format("run {}", info.id);
    const records::RunRecord record = records::read_run_record(info.settings_json, where);
    records::require_analysis_keys(record, where);
    const std::string dir = std::filesystem::path(info.experiment_path).parent_path().string();
    run_inputs::RunInputs inputs = run_inputs::inputs_of(record, run_inputs::RunFiles(info.inputs, dir));
    auto& slot = recorded_[info.id];
    slot = std::make_unique<PowerDemand>(std::move(inputs.demand));
    return slot.get();
  } catch (const std::exception& e) {
    why_not = e.what();
    return nullptr;
  }
}

std::optional<std::string> run_flight_plan(const RunInfo& info) {
  const std::optional<records::RunRecord> r = stored_record(info);
  // Empty: the run had no plan (a procedure), so nothing was predicted.
  if (!r || r->flight_plan_path.empty()) return std::nullopt;
  const std::optional<std::string> plan = r->flight_plan_path;
  if (find_input(info.inputs, InputRole::kFlightPlan, *plan) != nullptr) return plan;  // as the run used it
  namespace fs = std::filesystem;
  fs::path p(*plan);
  if (p.is_relative() && !info.experiment_path.empty()) {
    const fs::path beside = fs::path(info.experiment_path).parent_path() / p;
    if (fs::exists(beside)) return beside.string();
  }
  return p.string();
}

const PowerDemand* add_predicted_power(PowerSeries& p, const RunInfo& info, const ReportOptions& options,
                                       PlanCache& plans, std::vector<std::string>& warnings) {
  std::optional<std::string> plan_path;
  const std::optional<std::string> recorded =
      options.flight_plan_path.empty() ? run_recorded_demand(info) : std::optional<std::string>();
  if (!options.flight_plan_path.empty()) {
    plan_path = options.flight_plan_path;
  } else if (!recorded) {
    plan_path = run_flight_plan(info);
  }
  if (!plan_path && !recorded) {
    p.flight_plan = "none recorded in the run's settings (give one with --flight-plan)";
    return nullptr;
  }
  std::string why_not;
  const PowerDemand* demand = recorded                            ? plans.get_recorded(info, why_not)
                              : options.flight_plan_path.empty() ? plans.get(info, *plan_path, why_not)
                                                                 : plans.get(*plan_path, why_not);
  const std::string name = recorded ? fmt::format("recorded demand {}", *recorded) : *plan_path;
  if (demand == nullptr) {
    p.flight_plan = fmt::format("{} could not be read: {}", name, why_not);
    warnings.push_back(fmt::format("run {}: flight plan {}", info.id, p.flight_plan));
    return nullptr;
  }
  p.flight_plan = name;
  p.lower_fraction = demand->lower_fraction();
  p.upper_fraction = demand->upper_fraction();
  p.predicted_w.resize(p.time_s.size());
  for (std::size_t k = 0; k < p.time_s.size(); ++k) {
    p.predicted_w[k] = p.time_s[k] <= demand->end_s() + 1e-9 ? demand->power_at_w(p.time_s[k])
                                                             : std::numeric_limits<double>::quiet_NaN();
  }
  p.predicted_wh = cumulative_wh(p.time_s, p.predicted_w);
  return demand;
}

ReplayedLoad replayed_load(const SampleSeries& s) {
  ReplayedLoad r;
  if (s.time_s.size() < 2) return r;
  r.duration_s = s.time_s.back() - s.time_s.front();
  for (std::size_t k = 0; k + 1 < s.time_s.size(); ++k) {
    const double i = std::isnan(s.set_current_a[k]) ? s.battery_current_a[k] : s.set_current_a[k];
    const double w = s.string_voltage_v[k] * i;
    if (std::isfinite(w) && w > 0) r.energy_wh += w * (s.time_s[k + 1] - s.time_s[k]) / 3600.0;
  }
  return r;
}

}  // namespace hilstand::report
