#include "analysis/make_analysis.h"

#include "demand/flight_plan.h"
#include "demand/recorded_demand.h"

namespace hilstand::analysis {

AnalysisInputs inputs_from_files(const RunSettings& s, const RunFiles& files) {
  return run_inputs::inputs_of(with_settings({}, s), files);
}

AnalysisInputs inputs_from_experiment(const experiments::Experiment& e, const RunSettings& s) {
  std::vector<BatteryParams> packs;
  for (const auto& p : e.battery.packs) packs.push_back(p.params);
  if (!e.recorded_demand_path.empty()) {
    PowerDemand demand = recorded_power_demand(e.recorded_demand, packs, s.initial_soc, s.load_bound_fraction,
                                               s.load_bound_fraction);
    return {std::move(packs), std::move(demand)};
  }
  if (e.flight_plan_path.empty()) return {std::move(packs), run_inputs::no_demand(s.load_bound_fraction)};
  // The plan as read when the experiment was validated (what the run stores), not read again.
  const RunFiles files(e.inputs, "");
  const FlightPlan plan = parse_flight_plan(
      e.flight_plan_path, files.read(InputRole::kFlightPlan, e.flight_plan_path, "flight plan"),
      [&](const std::string& aircraft) { return files.read(InputRole::kAircraft, aircraft, "aircraft file"); });
  return {std::move(packs), run_inputs::string_demand(plan, s.load_bound_fraction)};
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
