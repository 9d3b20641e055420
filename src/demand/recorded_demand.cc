#include "demand/recorded_demand.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "common/open_circuit.h"
#include "model/battery_string.h"

namespace hilstand {

PowerDemand recorded_power_demand(const LoadProfile& profile, const std::vector<BatteryParams>& packs,
                                  double initial_soc, double lower_fraction, double upper_fraction, double dt_s) {
  if (profile.time_s.size() < 2) throw std::invalid_argument("recorded demand: the profile needs two samples");
  // The string power at each profile sample, held to the next one.
  std::vector<double> sample_w(profile.value.size());
  if (profile.kind == LoadProfile::Kind::kPower) {
    sample_w = profile.value;
  } else {
    if (packs.empty()) throw std::invalid_argument("recorded demand: a current profile needs the string's packs");
    BatteryString string(packs, initial_soc);
    for (std::size_t k = 0; k < profile.value.size(); ++k) {
      sample_w[k] = string.voltage_v() * profile.value[k];
      if (k + 1 < profile.value.size()) {
        string.step(profile.value[k], kOpenCircuitOhm, profile.time_s[k + 1] - profile.time_s[k]);
      }
    }
  }
  // Resampled at dt from the profile's start: sample n is the value in force at t0 + n dt.
  const double t0 = profile.start_s();
  const auto n = static_cast<std::size_t>(std::llround((profile.end_s() - t0) / dt_s));
  std::vector<double> median_w;
  median_w.reserve(n + 1);
  std::size_t k = 0;
  for (std::size_t i = 0; i <= n; ++i) {
    const double t = t0 + static_cast<double>(i) * dt_s;
    while (k + 1 < profile.time_s.size() && profile.time_s[k + 1] <= t + 1e-9) ++k;
    median_w.push_back(std::max(0.0, sample_w[k]));
  }
  if (median_w.size() < 2) median_w.push_back(median_w.back());
  return PowerDemand(std::move(median_w), dt_s, lower_fraction, upper_fraction);
}

}  // namespace hilstand
