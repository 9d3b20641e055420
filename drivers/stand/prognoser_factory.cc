#include "stand/prognoser_factory.h"

#include <chrono>
#include <cstdlib>
#include <vector>

#include "demand/flight_plan.h"
#include "demand/power_demand.h"
#include "reanalysis/analysis_settings.h"
#include "runner/prognoser_analysis.h"

namespace hilstand {

std::unique_ptr<LiveAnalysis> make_prognoser_analysis(const experiments::Experiment& e, bool real_time) {
  reanalysis::AnalysisSettings a;  // the same settings `hilstand reprocess` starts from
  a.prediction_interval_s = std::chrono::duration<double>(e.prognoser.prediction_interval).count();
  a.load_bound_fraction = e.prognoser.load_bound_fraction;
  a.detection_threshold_a = e.prognoser.detection_threshold_a;
  a.initial_soc = e.battery.initial_soc;
  a.cutoff_v = e.safety.pack_min_voltage_v;
  a.seed = e.seed;
  const PowerDemand demand = reanalysis::string_demand(load_flight_plan(e.flight_plan_path), a.load_bound_fraction);
  std::vector<BatteryParams> packs;
  for (const auto& p : e.battery.packs) packs.push_back(p.params);
  auto analysis =
      std::make_unique<PrognoserAnalysis>(std::move(packs), demand, reanalysis::prognoser_settings(a), real_time);
  if (const char* delay = std::getenv("HILSTAND_TEST_PREDICTION_DELAY_MS")) {
    analysis->slow_predictions_for_tests(std::chrono::milliseconds(std::strtol(delay, nullptr, 10)));
  }
  return analysis;
}

}  // namespace hilstand
