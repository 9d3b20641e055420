// replay_warnings: the experiment's current profile set against the flight
// plan its prognoser predicts with (experiment.h).

#include <algorithm>
#include <chrono>

#include "common/open_circuit.h"
#include "demand/power_demand.h"
#include "demand/recorded_demand.h"
#include "experiments/experiment.h"
#include "model/battery_string.h"

namespace hilstand::experiments {

std::vector<std::string> replay_warnings(const Experiment& e) {
  // A procedure's length depends on its stop conditions: nothing to compare.
  if (e.procedure || (e.flight_plan_path.empty() && e.recorded_demand_path.empty())) return {};
  std::vector<BatteryParams> packs;
  for (const PackSpec& p : e.battery.packs) packs.push_back(p.params);
  const double bound = e.prognoser.load_bound_fraction;
  const PowerDemand demand = [&] {
    if (!e.recorded_demand_path.empty()) {
      return recorded_power_demand(e.recorded_demand, packs, e.battery.initial_soc, bound, bound);
    }
    DemandOptions options;
    options.lower_fraction = bound;
    options.upper_fraction = bound;
    return sample_power_demand(load_flight_plan(e.flight_plan_path), BatteryStringId::kB12, options);
  }();

  ReplayedLoad replayed;
  replayed.duration_s = e.profile.end_s() - e.profile.start_s();
  if (e.profile.kind == LoadProfile::Kind::kPower) {
    for (std::size_t k = 0; k + 1 < e.profile.time_s.size(); ++k) {
      replayed.energy_wh += e.profile.value[k] * (e.profile.time_s[k + 1] - e.profile.time_s[k]) / 3600.0;
    }
  } else {
    // The string's energy along the current profile: the packs in series
    // (model/battery_string.h) from the initial SOC, each sample's current held to the next.
    BatteryString string(packs, e.battery.initial_soc);
    for (std::size_t k = 0; k + 1 < e.profile.time_s.size(); ++k) {
      const double i = e.profile.value[k], dt = e.profile.time_s[k + 1] - e.profile.time_s[k];
      replayed.energy_wh += std::max(0.0, string.voltage_v() * i) * dt / 3600.0;
      string.step(i, kOpenCircuitOhm, dt);
    }
  }
  const double interval_s = e.prognoser.prediction_interval_s;
  return replay_against_demand(replayed, demand, interval_s);
}

}  // namespace hilstand::experiments
