#include "model/simulate.h"

#include <cmath>

namespace hilstand {

SimulationResult simulate(const BatteryModel& model, const LoadProfile& profile, const SimulationOptions& options) {
  SimulationResult result;
  BatteryState x = model.state_at_soc(options.soc0);
  const double t0 = profile.start_s();
  const auto steps = static_cast<long>(std::floor((profile.end_s() - t0) / options.dt_s + 1e-6));
  result.samples.reserve(static_cast<std::size_t>(steps) + 1);
  double previous_v = model.voltage_v(x);
  double previous_t = t0;
  for (long k = 0; k <= steps; ++k) {
    const double t = t0 + static_cast<double>(k) * options.dt_s;
    const double v = model.voltage_v(x);
    const double demand = profile.value_at(t);
    const double i = profile.kind == LoadProfile::Kind::kPower ? demand / v : demand;
    if (options.cutoff_v && v <= *options.cutoff_v) {
      result.reached_cutoff = true;
      const double span = previous_v - v;
      const double frac = span > 0 ? (previous_v - *options.cutoff_v) / span : 1.0;
      result.cutoff_time_s = previous_t + frac * (t - previous_t);
      result.samples.push_back({t, i, v, model.soc(x)});
      break;
    }
    result.samples.push_back({t, i, v, model.soc(x)});
    previous_v = v;
    previous_t = t;
    if (k < steps) x = model.step(x, i, options.dt_s, options.integrator);
  }
  return result;
}

}  // namespace hilstand
