// Fig. 6, measured power and energy (run_power.h).

#include "report/run_power.h"

#include <cmath>
#include <limits>

namespace hilstand::report {

std::vector<double> cumulative_wh(const std::vector<double>& time_s, const std::vector<double>& power_w) {
  std::vector<double> wh(time_s.size(), std::numeric_limits<double>::quiet_NaN());
  double sum_j = 0;
  for (std::size_t k = 0; k < time_s.size(); ++k) {
    if (k > 0 && std::isfinite(power_w[k - 1])) sum_j += power_w[k - 1] * (time_s[k] - time_s[k - 1]);
    wh[k] = sum_j / 3600.0;
  }
  return wh;
}

PowerSeries measured_power(const SampleSeries& s) {
  PowerSeries p;
  p.time_s = s.time_s;
  p.measured_w.resize(s.time_s.size());
  for (std::size_t k = 0; k < s.time_s.size(); ++k) p.measured_w[k] = s.string_voltage_v[k] * s.battery_current_a[k];
  p.measured_wh = cumulative_wh(p.time_s, p.measured_w);
  return p;
}

}  // namespace hilstand::report
