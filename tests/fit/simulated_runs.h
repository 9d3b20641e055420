#pragma once
// Current profiles and the pack the fit tests simulate.

#include <cmath>
#include <string>
#include <vector>

#include "model/battery_file.h"

namespace hilstand::fit::testing {

inline BatteryParams edge_pack() {
  return load_battery_file(std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/edge540-pack.toml").params;
}

inline std::vector<double> ten_hz_times(double duration_s, double dt_s = 0.1) {
  std::vector<double> t;
  for (int k = 0; k * dt_s <= duration_s + 1e-9; ++k) t.push_back(k * dt_s);
  return t;
}

// A flight-like string current: climbs, cruise, dashes and rests (A, discharge positive).
inline std::vector<double> flight_like_current_a(const std::vector<double>& time_s) {
  std::vector<double> i;
  for (double t : time_s) {
    const double phase = std::fmod(t, 120.0);
    double a = phase < 20 ? 35.0 : phase < 80 ? 15.0 : phase < 100 ? 25.0 : 2.0;
    if (t < 1.0) a = 0.0;  // at rest at the first row
    i.push_back(a);
  }
  return i;
}

}  // namespace hilstand::fit::testing
