#pragma once
// The six-element equivalent-circuit battery model (paper Section 3, Fig. 3;
// full equations in src/model/README.md, after NASA's
// BatteryCircuit model). One pure, const model shared by the UKF, the predictor
// and the simulated rig, so all three run the same equations; the equations
// themselves are templates in equations.h, which the parameter fit runs on
// ceres::Jet.

#include <Eigen/Core>

#include "model/equations.h"

namespace hilstand {

// Parameters of one cell or pack, SI units. Names follow the paper's symbols.
struct BatteryParams {
  double q_max_c = 0;   // charge in C_b at full charge
  double C_max_c = 0;   // usable capacity: SOC runs from q_max (1) to q_max - C_max (0)
  double C_b0_f = 0, C_b1_f = 0, C_b2_f = 0, C_b3_f = 0;  // Eq. 1, cubic in SOC
  double R_s_ohm = 0;   // series RC pair
  double C_s_f = 0;
  double R_cp0_ohm = 0, R_cp1_ohm = 0, R_cp2 = 0;  // Eq. 3
  double C_cp0_f = 0, C_cp1_f = 0, C_cp2 = 0;      // Eq. 2
  double R_self_ohm = 0;  // self-discharge, in parallel with the terminals
};

// State (q_b, q_cp, q_cs) in coulombs, as a fixed-size Eigen vector so the
// filter and the predictor can do linear algebra on it, with named accessors.
class BatteryState : public Eigen::Vector3d {
 public:
  using Base = Eigen::Vector3d;
  static constexpr int kSize = 3;

  BatteryState() : Base(Base::Zero()) {}
  BatteryState(double q_b_c, double q_cp_c, double q_cs_c) : Base(q_b_c, q_cp_c, q_cs_c) {}
  template <typename Other>
  BatteryState(const Eigen::MatrixBase<Other>& other) : Base(other) {}  // NOLINT: Eigen expressions
  template <typename Other>
  BatteryState& operator=(const Eigen::MatrixBase<Other>& other) {
    Base::operator=(other);
    return *this;
  }

  double q_b_c() const { return (*this)(0); }
  double q_cp_c() const { return (*this)(1); }
  double q_cs_c() const { return (*this)(2); }
  double& q_b_c() { return (*this)(0); }
  double& q_cp_c() { return (*this)(1); }
  double& q_cs_c() { return (*this)(2); }
};

enum class Integrator { kEuler, kRk4 };

class BatteryModel {
 public:
  explicit BatteryModel(const BatteryParams& p) : p_(p) {}

  const BatteryParams& params() const { return p_; }

  // Eq. 4: SOC = 1 - (q_max - q_b) / C_max.
  double soc(const BatteryState& x) const { return equations::soc(p_, x.q_b_c()); }
  double C_b(double soc) const;   // Eq. 1
  double C_cp(double soc) const;  // Eq. 2
  double R_cp(double soc) const;  // Eq. 3

  // Terminal voltage V = V_b - V_cp - V_cs. It depends on the state only: the
  // current acts through the RC pairs, so there is no direct feedthrough.
  double voltage_v(const BatteryState& x) const;
  // Open-circuit voltage at a given SOC: V_b with the RC pairs at rest.
  double open_circuit_voltage_v(double soc) const;

  // dx/dt for terminal current `current_a`, positive for discharge.
  BatteryState derivative(const BatteryState& x, double current_a) const;
  // One step of length dt_s with the current held constant over the step.
  BatteryState step(const BatteryState& x, double current_a, double dt_s,
                    Integrator integrator = Integrator::kEuler) const;

  // At rest at the given SOC (q_b from Eq. 4, RC pairs discharged).
  BatteryState state_at_soc(double soc) const;
  BatteryState full_state() const { return state_at_soc(1.0); }

  // True when the terminal voltage is at or below the threshold (e.g. 17 V cut-off).
  bool below_threshold(const BatteryState& x, double threshold_v) const {
    return voltage_v(x) <= threshold_v;
  }

 private:
  BatteryParams p_;
};

}  // namespace hilstand
