#include "model/battery_model.h"

#include <cmath>

namespace hilstand {

double BatteryModel::C_b(double soc) const {
  return p_.C_b0_f + soc * (p_.C_b1_f + soc * (p_.C_b2_f + soc * p_.C_b3_f));  // Eq. 1
}

double BatteryModel::C_cp(double soc) const {
  return p_.C_cp0_f + p_.C_cp1_f * std::exp(p_.C_cp2 * soc);  // Eq. 2
}

double BatteryModel::R_cp(double soc) const {
  return p_.R_cp0_ohm + p_.R_cp1_ohm * std::exp(p_.R_cp2 * soc);  // Eq. 3
}

double BatteryModel::voltage_v(const BatteryState& x) const {
  const double s = soc(x);
  const double V_b = x.q_b_c() / C_b(s);
  const double V_cp = x.q_cp_c() / C_cp(s);
  const double V_cs = x.q_cs_c() / p_.C_s_f;
  return V_b - V_cp - V_cs;
}

double BatteryModel::open_circuit_voltage_v(double soc) const {
  const double q_b = p_.q_max_c - (1.0 - soc) * p_.C_max_c;
  return q_b / C_b(soc);
}

BatteryState BatteryModel::derivative(const BatteryState& x, double current_a) const {
  const double s = soc(x);
  const double V_b = x.q_b_c() / C_b(s);
  const double V_cp = x.q_cp_c() / C_cp(s);
  const double V_cs = x.q_cs_c() / p_.C_s_f;
  const double V = V_b - V_cp - V_cs;
  const double i_b = current_a + V / p_.R_self_ohm;  // i_self = V / R_self
  return BatteryState(-i_b,                          // dq_b/dt
                      i_b - V_cp / R_cp(s),          // dq_cp/dt
                      i_b - V_cs / p_.R_s_ohm);      // dq_cs/dt
}

BatteryState BatteryModel::step(const BatteryState& x, double current_a, double dt_s,
                                Integrator integrator) const {
  if (integrator == Integrator::kEuler) return BatteryState(x + dt_s * derivative(x, current_a));
  const BatteryState k1 = derivative(x, current_a);
  const BatteryState k2 = derivative(BatteryState(x + 0.5 * dt_s * k1), current_a);
  const BatteryState k3 = derivative(BatteryState(x + 0.5 * dt_s * k2), current_a);
  const BatteryState k4 = derivative(BatteryState(x + dt_s * k3), current_a);
  return BatteryState(x + (dt_s / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4));
}

BatteryState BatteryModel::state_at_soc(double soc) const {
  return BatteryState(p_.q_max_c - (1.0 - soc) * p_.C_max_c, 0.0, 0.0);
}

}  // namespace hilstand
