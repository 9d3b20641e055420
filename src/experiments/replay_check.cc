// replay_warnings: the experiment's current profile set against the flight
// plan its prognoser predicts with (experiment.h).

#include <chrono>
#include <cmath>

#include "demand/power_demand.h"
#include "experiments/experiment.h"
#include "model/simulate.h"

namespace hilstand::experiments {

std::vector<std::string> replay_warnings(const Experiment& e) {
  const FlightPlan plan = load_flight_plan(e.flight_plan_path);
  DemandOptions options;
  options.lower_fraction = e.prognoser.load_bound_fraction;
  options.upper_fraction = e.prognoser.load_bound_fraction;
  const PowerDemand demand = sample_power_demand(plan, BatteryStringId::kB12, options);

  ReplayedLoad replayed;
  replayed.duration_s = e.profile.end_s() - e.profile.start_s();
  if (e.profile.kind == LoadProfile::Kind::kPower) {
    for (std::size_t k = 0; k + 1 < e.profile.time_s.size(); ++k) {
      replayed.energy_wh += e.profile.value[k] * (e.profile.time_s[k + 1] - e.profile.time_s[k]) / 3600.0;
    }
  } else {
    // The string's energy along the current profile: each pack simulated from
    // the initial SOC (the packs carry the same current), voltages summed.
    std::vector<double> string_v;
    std::vector<double> current;
    for (const PackSpec& p : e.battery.packs) {
      SimulationOptions so;
      so.dt_s = e.profile.nominal_step_s();
      so.soc0 = e.battery.initial_soc;
      const SimulationResult r = simulate(BatteryModel(p.params), e.profile, so);
      if (string_v.empty()) {
        string_v.assign(r.samples.size(), 0.0);
        for (const auto& s : r.samples) current.push_back(s.current_a);
      }
      for (std::size_t k = 0; k < r.samples.size() && k < string_v.size(); ++k) string_v[k] += r.samples[k].voltage_v;
    }
    for (std::size_t k = 0; k + 1 < string_v.size(); ++k) {
      replayed.energy_wh += std::max(0.0, string_v[k] * current[k]) * e.profile.nominal_step_s() / 3600.0;
    }
  }
  const double interval_s = std::chrono::duration<double>(e.prognoser.prediction_interval).count();
  return replay_against_demand(replayed, demand, interval_s);
}

}  // namespace hilstand::experiments
