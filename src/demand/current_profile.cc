#include "demand/current_profile.h"

#include <fmt/format.h>
#include <fmt/ostream.h>

#include <algorithm>

#include "model/battery_string.h"

namespace hilstand {

CurrentProfile derive_current_profile(const PowerDemand& demand, const std::vector<BatteryParams>& packs,
                                      const CurrentProfileOptions& options) {
  BatteryString string(packs, options.soc0);
  CurrentProfile out;
  out.profile.path = "(derived from a flight plan)";
  out.profile.kind = LoadProfile::Kind::kCurrent;
  out.profile.time_s.reserve(demand.size());
  out.profile.value.reserve(demand.size());
  out.min_pack_voltage_v = string.min_pack_voltage_v();
  double charge_c = 0;
  for (std::size_t k = 0; k < demand.size(); ++k) {
    const double i_a = demand.power_w(k, options.demand_case) / string.voltage_v();
    out.profile.time_s.push_back(demand.time_s(k));
    out.profile.value.push_back(i_a);
    if (k + 1 < demand.size()) {
      string.step(i_a, BatteryString::kOpen, demand.dt_s(), options.integrator);
      charge_c += i_a * demand.dt_s();
      out.min_pack_voltage_v = std::min(out.min_pack_voltage_v, string.min_pack_voltage_v());
    }
  }
  out.final_min_soc = string.pack_soc(0);
  for (std::size_t p = 1; p < string.size(); ++p) out.final_min_soc = std::min(out.final_min_soc, string.pack_soc(p));
  out.charge_ah = charge_c / 3600.0;
  return out;
}

void write_current_profile_csv(std::ostream& out, const LoadProfile& profile) {
  out << "time_s,current_a\n";
  for (std::size_t k = 0; k < profile.time_s.size(); ++k) {
    fmt::print(out, "{:.4f},{:.4f}\n", profile.time_s[k], profile.value[k]);
  }
}

}  // namespace hilstand
