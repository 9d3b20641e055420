#pragma once
// Shared inputs of the prognosis tests: the default pack, the sample plan's
// B1,2 demand, and the true string flown along it.

#include <limits>
#include <string>
#include <vector>

#include "demand/flight_plan.h"
#include "demand/power_demand.h"
#include "model/battery_file.h"
#include "model/battery_string.h"
#include "prognosis/predictor.h"

namespace hilstand::testing {

inline constexpr double kNoParasitic = std::numeric_limits<double>::infinity();

inline BatteryParams edge_pack() {
  return load_battery_file(std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/edge540-pack.toml").params;
}
inline PowerDemand sample_plan_demand() {
  return sample_power_demand(
      load_flight_plan(std::string(HILSTAND_SOURCE_DIR) + "/profiles/flightplans/edge540-sample.toml"),
      BatteryStringId::kB12);
}
inline std::vector<PackBelief> exact_packs(const BatteryString& s) {
  std::vector<PackBelief> b;
  for (std::size_t k = 0; k < s.size(); ++k) b.push_back(exact_belief(s.model(k), s.state(k)));
  return b;
}
// Flies the true string along `factor` times the median demand from 0 to t_end_s.
inline void fly(BatteryString& s, const PowerDemand& d, double t_end_s, double factor = 1.0,
                double R_p_ohm = kNoParasitic) {
  const auto steps = static_cast<long>(std::llround(t_end_s / d.dt_s()));
  for (long k = 0; k < steps; ++k) {
    s.step(factor * d.power_w(static_cast<std::size_t>(k)) / s.voltage_v(), R_p_ohm, d.dt_s());
  }
}
// A constant demand of power_w over duration_s, no bounds spread unless asked.
inline PowerDemand constant_demand(double power_w, double duration_s, double fraction = 0.3, double dt_s = 0.1) {
  const auto n = static_cast<std::size_t>(std::llround(duration_s / dt_s));
  return PowerDemand(std::vector<double>(n + 1, power_w), dt_s, fraction, fraction);
}

}  // namespace hilstand::testing
