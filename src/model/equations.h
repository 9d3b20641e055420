#pragma once
// The equations of the six-element equivalent-circuit model (src/model/README.md,
// "Equations"), written once as templates over the scalar type: BatteryModel
// runs them on double, the parameter fit (src/fit) on ceres::Jet for automatic
// derivatives. `P` is any struct with BatteryParams' field names (BatteryParams
// itself, or FitParams<T> in src/fit); `T` is the scalar of the state. The
// operations and their order are those BatteryModel always had, so its results
// are bit-identical to the hand-written double version.

#include <cmath>

namespace hilstand::equations {

// (q_b, q_cp, q_cs) in coulombs.
template <typename T>
struct State {
  T q_b_c;
  T q_cp_c;
  T q_cs_c;
};

// Eq. 4: SOC = 1 - (q_max - q_b) / C_max.
template <typename P, typename T>
T soc(const P& p, const T& q_b_c) {
  return 1.0 - (p.q_max_c - q_b_c) / p.C_max_c;
}

// Eq. 1: C_b = C_b0 + C_b1 SOC + C_b2 SOC^2 + C_b3 SOC^3, in Horner form.
template <typename P, typename T>
T C_b(const P& p, const T& soc) {
  return p.C_b0_f + soc * (p.C_b1_f + soc * (p.C_b2_f + soc * p.C_b3_f));
}

// Eq. 2: C_cp = C_cp0 + C_cp1 exp(C_cp2 SOC).
template <typename P, typename T>
T C_cp(const P& p, const T& soc) {
  using std::exp;
  return p.C_cp0_f + p.C_cp1_f * exp(p.C_cp2 * soc);
}

// Eq. 3: R_cp = R_cp0 + R_cp1 exp(R_cp2 SOC).
template <typename P, typename T>
T R_cp(const P& p, const T& soc) {
  using std::exp;
  return p.R_cp0_ohm + p.R_cp1_ohm * exp(p.R_cp2 * soc);
}

// V = V_b - V_cp - V_cs.
template <typename P, typename T>
T voltage_v(const P& p, const State<T>& x) {
  const T s = soc(p, x.q_b_c);
  const T V_b = x.q_b_c / C_b(p, s);
  const T V_cp = x.q_cp_c / C_cp(p, s);
  const T V_cs = x.q_cs_c / p.C_s_f;
  return V_b - V_cp - V_cs;
}

// Open-circuit voltage at `soc`: V_b with the RC pairs at rest.
template <typename P, typename T>
T open_circuit_voltage_v(const P& p, const T& soc) {
  const T q_b = p.q_max_c - (1.0 - soc) * p.C_max_c;
  return q_b / C_b(p, soc);
}

// dx/dt for terminal current `current_a` (positive for discharge). R_self sits
// across the terminals: i_b = i + V / R_self.
template <typename P, typename T, typename I>
State<T> derivative(const P& p, const State<T>& x, const I& current_a) {
  const T s = soc(p, x.q_b_c);
  const T V_b = x.q_b_c / C_b(p, s);
  const T V_cp = x.q_cp_c / C_cp(p, s);
  const T V_cs = x.q_cs_c / p.C_s_f;
  const T V = V_b - V_cp - V_cs;
  const T i_b = current_a + V / p.R_self_ohm;
  return State<T>{-i_b,                      // dq_b/dt
                  i_b - V_cp / R_cp(p, s),   // dq_cp/dt
                  i_b - V_cs / p.R_s_ohm};   // dq_cs/dt
}

// x + h k, element by element.
template <typename T, typename H>
State<T> add_scaled(const State<T>& x, const H& h, const State<T>& k) {
  return State<T>{x.q_b_c + h * k.q_b_c, x.q_cp_c + h * k.q_cp_c, x.q_cs_c + h * k.q_cs_c};
}

// One forward-Euler step of dt_s with the current held over the step.
template <typename P, typename T, typename I, typename D>
State<T> euler_step(const P& p, const State<T>& x, const I& current_a, const D& dt_s) {
  return add_scaled(x, dt_s, derivative(p, x, current_a));
}

// One classical Runge-Kutta step of dt_s with the current held over the step.
template <typename P, typename T, typename I, typename D>
State<T> rk4_step(const P& p, const State<T>& x, const I& current_a, const D& dt_s) {
  const State<T> k1 = derivative(p, x, current_a);
  const State<T> k2 = derivative(p, add_scaled(x, 0.5 * dt_s, k1), current_a);
  const State<T> k3 = derivative(p, add_scaled(x, 0.5 * dt_s, k2), current_a);
  const State<T> k4 = derivative(p, add_scaled(x, dt_s, k3), current_a);
  // (k1 + 2 k2 + 2 k3 + k4), summed left to right.
  const State<T> sum{((k1.q_b_c + 2.0 * k2.q_b_c) + 2.0 * k3.q_b_c) + k4.q_b_c,
                     ((k1.q_cp_c + 2.0 * k2.q_cp_c) + 2.0 * k3.q_cp_c) + k4.q_cp_c,
                     ((k1.q_cs_c + 2.0 * k2.q_cs_c) + 2.0 * k3.q_cs_c) + k4.q_cs_c};
  return add_scaled(x, dt_s / 6.0, sum);
}

// At rest at `soc`: q_b from Eq. 4, the RC pairs discharged.
template <typename P, typename T>
State<T> state_at_soc(const P& p, const T& soc) {
  return State<T>{p.q_max_c - (1.0 - soc) * p.C_max_c, T(0.0), T(0.0)};
}

}  // namespace hilstand::equations
