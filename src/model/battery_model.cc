#include "model/battery_model.h"

namespace hilstand {
namespace {

equations::State<double> to_equations(const BatteryState& x) { return {x.q_b_c(), x.q_cp_c(), x.q_cs_c()}; }
BatteryState from_equations(const equations::State<double>& x) { return BatteryState(x.q_b_c, x.q_cp_c, x.q_cs_c); }

}  // namespace

// The equations themselves are in equations.h, shared with the parameter fit.

double BatteryModel::C_b(double soc) const { return equations::C_b(p_, soc); }

double BatteryModel::C_cp(double soc) const { return equations::C_cp(p_, soc); }

double BatteryModel::R_cp(double soc) const { return equations::R_cp(p_, soc); }

double BatteryModel::voltage_v(const BatteryState& x) const { return equations::voltage_v(p_, to_equations(x)); }

double BatteryModel::open_circuit_voltage_v(double soc) const { return equations::open_circuit_voltage_v(p_, soc); }

BatteryState BatteryModel::derivative(const BatteryState& x, double current_a) const {
  return from_equations(equations::derivative(p_, to_equations(x), current_a));
}

BatteryState BatteryModel::step(const BatteryState& x, double current_a, double dt_s, Integrator integrator) const {
  const equations::State<double> s = to_equations(x);
  return from_equations(integrator == Integrator::kEuler ? equations::euler_step(p_, s, current_a, dt_s)
                                                         : equations::rk4_step(p_, s, current_a, dt_s));
}

BatteryState BatteryModel::state_at_soc(double soc) const { return from_equations(equations::state_at_soc(p_, soc)); }

}  // namespace hilstand
