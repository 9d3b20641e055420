#include "model/battery_string.h"

#include <algorithm>

namespace hilstand {

BatteryString::BatteryString(std::vector<BatteryParams> packs, double soc0) {
  models_.reserve(packs.size());
  for (const auto& p : packs) {
    models_.emplace_back(p);
    states_.push_back(models_.back().state_at_soc(soc0));
  }
}

double BatteryString::voltage_v() const {
  double v = 0;
  for (std::size_t i = 0; i < models_.size(); ++i) v += pack_voltage_v(i);
  return v;
}

double BatteryString::min_pack_voltage_v() const {
  double v = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < models_.size(); ++i) v = std::min(v, pack_voltage_v(i));
  return v;
}

double BatteryString::step(double load_current_a, double R_p_ohm, double dt_s, Integrator integrator) {
  const double i_a = load_current_a + parasitic_current_a(R_p_ohm);
  for (std::size_t k = 0; k < models_.size(); ++k) states_[k] = models_[k].step(states_[k], i_a, dt_s, integrator);
  return i_a;
}

}  // namespace hilstand
