#include "analysis/make_analysis.h"

#include "demand/flight_plan.h"
#include "demand/recorded_demand.h"
#include "common/table.h"
#include "model/load_profile.h"

namespace hilstand::analysis {

namespace {

// A run with no plan (a procedure) is estimated, never predicted
// (prognoser_settings sets predict = false): the prognoser still takes a
// demand, and this one, never used, says so.
PowerDemand no_demand(double load_bound_fraction) {
  return PowerDemand({0.0, 0.0}, 0.1, load_bound_fraction, load_bound_fraction);
}

}  // namespace

AnalysisInputs inputs_from_files(const RunSettings& s, const RunFiles& files) {
  std::vector<BatteryParams> packs = pack_params(s, files);
  if (!s.recorded_demand_path.empty()) {
    const LoadProfile recorded = profile_from_table(parse_numeric_table(
        files.read(InputRole::kRecordedDemand, s.recorded_demand_path, "recorded demand"), s.recorded_demand_path));
    PowerDemand demand = recorded_power_demand(recorded, packs, s.initial_soc, s.load_bound_fraction, s.load_bound_fraction);
    return {std::move(packs), std::move(demand)};
  }
  if (s.flight_plan_path.empty()) return {std::move(packs), no_demand(s.load_bound_fraction)};
  const FlightPlan plan = parse_flight_plan(
      s.flight_plan_path, files.read(InputRole::kFlightPlan, s.flight_plan_path, "flight plan"),
      [&](const std::string& aircraft) { return files.read(InputRole::kAircraft, aircraft, "aircraft file"); });
  return {std::move(packs), string_demand(plan, s.load_bound_fraction)};
}

AnalysisInputs inputs_from_experiment(const experiments::Experiment& e, const RunSettings& s) {
  std::vector<BatteryParams> packs;
  for (const auto& p : e.battery.packs) packs.push_back(p.params);
  if (!e.recorded_demand_path.empty()) {
    PowerDemand demand = recorded_power_demand(e.recorded_demand, packs, s.initial_soc, s.load_bound_fraction,
                                               s.load_bound_fraction);
    return {std::move(packs), std::move(demand)};
  }
  if (e.flight_plan_path.empty()) return {std::move(packs), no_demand(s.load_bound_fraction)};
  // The plan as read when the experiment was validated (what the run stores), not read again.
  const RunFiles files(e.inputs, "");
  const FlightPlan plan = parse_flight_plan(
      e.flight_plan_path, files.read(InputRole::kFlightPlan, e.flight_plan_path, "flight plan"),
      [&](const std::string& aircraft) { return files.read(InputRole::kAircraft, aircraft, "aircraft file"); });
  return {std::move(packs), string_demand(plan, s.load_bound_fraction)};
}

std::unique_ptr<PrognoserAnalysis> make_analysis(const RunSettings& s, AnalysisInputs inputs, Timing timing,
                                                 PredictionPool* pool) {
  return std::make_unique<PrognoserAnalysis>(std::move(inputs.packs), inputs.demand, prognoser_settings(s),
                                             timing == Timing::kRealTime, pool);
}

std::unique_ptr<PrognoserAnalysis> make_live_analysis(const experiments::Experiment& e, Timing timing,
                                                      PredictionPool* pool) {
  const RunSettings s = run_settings(e);  // what `hilstand reprocess` starts from
  return make_analysis(s, inputs_from_experiment(e, s), timing, pool);
}

}  // namespace hilstand::analysis
