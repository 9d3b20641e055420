#include "model/battery_model.h"

#include <gtest/gtest.h>

#include <cmath>

#include "model/battery_file.h"

namespace hilstand {
namespace {

std::string profile_path(const std::string& name) { return std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/" + name; }

BatteryModel edge_pack() { return BatteryModel(load_battery_file(profile_path("edge540-pack.toml")).params); }
BatteryModel nasa_cell() { return BatteryModel(load_battery_file(profile_path("nasa-18650-cell.toml")).params); }

// Reference sheet: V_b = 7856.33 / 1878.16 = 4.183 V at SOC 1.
TEST(BatteryModel, CellOpenCircuitVoltageAtFullChargeMatchesReference) {
  const BatteryModel cell = nasa_cell();
  EXPECT_NEAR(cell.voltage_v(cell.full_state()), 4.183, 0.0005);
  EXPECT_NEAR(cell.open_circuit_voltage_v(1.0), 4.183, 0.0005);
}

// Reference sheet: 20.9 / 19.4 / 18.9 / 18.2 / 14.7 V at SOC 1 / 0.6 / 0.4 / 0.1 / 0.
TEST(BatteryModel, PackOpenCircuitVoltagesMatchReference) {
  const BatteryModel pack = edge_pack();
  const std::pair<double, double> expected[] = {{1.0, 20.9}, {0.6, 19.4}, {0.4, 18.9}, {0.1, 18.2}, {0.0, 14.7}};
  for (auto [soc, v] : expected) {
    EXPECT_NEAR(pack.voltage_v(pack.state_at_soc(soc)), v, 0.05) << "SOC " << soc;
  }
}

TEST(BatteryModel, SocFollowsEquationFour) {
  const BatteryModel pack = edge_pack();
  EXPECT_DOUBLE_EQ(pack.soc(pack.full_state()), 1.0);
  EXPECT_NEAR(pack.soc(pack.state_at_soc(0.37)), 0.37, 1e-12);
}

// Under constant current the charge leaving C_b is the current's integral plus
// the self-discharge through R_self, and nothing else.
TEST(BatteryModel, ChargeIsConservedUnderConstantCurrent) {
  const BatteryModel pack = edge_pack();
  BatteryState x = pack.full_state();
  const double i_a = 20.0, dt_s = 0.1;
  double self_c = 0;
  for (int k = 0; k < 6000; ++k) {
    self_c += pack.voltage_v(x) / pack.params().R_self_ohm * dt_s;
    x = pack.step(x, i_a, dt_s);
  }
  const double drawn_c = pack.full_state().q_b_c() - x.q_b_c();
  EXPECT_NEAR(drawn_c, i_a * 600.0 + self_c, 1e-6);
  EXPECT_NEAR(pack.soc(x), 1.0 - (i_a * 600.0 + self_c) / pack.params().C_max_c, 1e-9);
}

// After a current step, each RC pair charges with its own time constant: at
// t = tau, q_cs has reached 1 - 1/e of its final value i * tau.
TEST(BatteryModel, SeriesRcPairHasItsTimeConstant) {
  BatteryParams p = load_battery_file(profile_path("edge540-pack.toml")).params;
  p.R_self_ohm = 1e12;  // isolate the pair from self-discharge
  const BatteryModel pack(p);
  const double tau_s = p.R_s_ohm * p.C_s_f;
  BatteryState x = pack.state_at_soc(0.8);
  const double i_a = 10.0, dt_s = 0.001;
  const int steps = static_cast<int>(std::round(tau_s / dt_s));
  for (int k = 0; k < steps; ++k) x = pack.step(x, i_a, dt_s, Integrator::kRk4);
  EXPECT_NEAR(x.q_cs_c() / (i_a * tau_s), 1.0 - std::exp(-1.0), 1e-3);
  // V_cs settles at i * R_s: the ohmic drop the pair represents.
  for (int k = 0; k < 10 * steps; ++k) x = pack.step(x, i_a, dt_s, Integrator::kRk4);
  EXPECT_NEAR(x.q_cs_c() / p.C_s_f, i_a * p.R_s_ohm, 1e-4);
}

TEST(BatteryModel, ConcentrationRcPairHasItsTimeConstant) {
  BatteryParams p = load_battery_file(profile_path("edge540-pack.toml")).params;
  p.R_self_ohm = 1e12;
  const BatteryModel pack(p);
  const double soc = 0.9;  // R_cp depends on SOC: hold SOC nearly still with a small current
  const double tau_s = pack.R_cp(soc) * pack.C_cp(soc);
  BatteryState x = pack.state_at_soc(soc);
  const double i_a = 1.0, dt_s = 0.0005;
  const int steps = static_cast<int>(std::round(tau_s / dt_s));
  for (int k = 0; k < steps; ++k) x = pack.step(x, i_a, dt_s, Integrator::kRk4);
  EXPECT_NEAR(x.q_cp_c() / (i_a * tau_s), 1.0 - std::exp(-1.0), 2e-3);
}

// Forward Euler and RK4 converge to the same trajectory as the step shrinks.
TEST(BatteryModel, EulerAndRk4AgreeAsTheStepShrinks) {
  const BatteryModel pack = edge_pack();
  auto run = [&](double dt_s, Integrator integrator) {
    BatteryState x = pack.full_state();
    const int steps = static_cast<int>(std::round(300.0 / dt_s));
    for (int k = 0; k < steps; ++k) {
      const double t = k * dt_s;
      x = pack.step(x, t < 100 ? 40.0 : 15.0, dt_s, integrator);
    }
    return pack.voltage_v(x);
  };
  const double reference = run(0.001, Integrator::kRk4);
  double previous_error = 1e9;
  for (double dt_s : {0.5, 0.1, 0.02}) {
    const double error = std::abs(run(dt_s, Integrator::kEuler) - reference);
    EXPECT_LT(error, previous_error) << "dt " << dt_s;
    previous_error = error;
  }
  EXPECT_LT(previous_error, 1e-3);
  EXPECT_NEAR(run(0.1, Integrator::kRk4), reference, 1e-4);
}

TEST(BatteryModel, ThresholdCrossing) {
  const BatteryModel pack = edge_pack();
  EXPECT_FALSE(pack.below_threshold(pack.full_state(), 17.0));
  EXPECT_TRUE(pack.below_threshold(pack.state_at_soc(0.0), 17.0));
}

}  // namespace
}  // namespace hilstand
