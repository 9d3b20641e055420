// model/equations.h is the one place the model's equations are written; the
// fit runs them on ceres::Jet, BatteryModel on double. Moving them there must
// not have moved any result: this pins 40 000 Euler and RK4 steps, bit for bit,
// to what the hand-written BatteryModel computed before (an FNV-1a hash of
// every double; on this platform's libm, as CI runs).

#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>

#include "model/battery_model.h"

namespace hilstand {
namespace {

TEST(Equations, BatteryModelIsBitIdenticalToTheHandWrittenModel) {
  // The NASA cell with a non-zero C_cp1 and C_cp2, so every term is exercised.
  const BatteryParams p{7856.3254, 7777,   27.055726, 2079.9,  1.2,  -230, 0.0538926, 234.387,
                        0.0697776, 0.2204757, -37.223, 14.8223, 3.0, -1.5, 1e4};
  const BatteryModel m(p);
  std::uint64_t h = 1469598103934665603ull;
  auto mix = [&](double d) {
    std::uint64_t u;
    std::memcpy(&u, &d, 8);
    h = (h ^ u) * 1099511628211ull;
  };
  for (int integ = 0; integ < 2; ++integ) {
    BatteryState x = m.state_at_soc(0.97);
    for (int k = 0; k < 20000; ++k) {
      const double i = 2.0 + 1.5 * ((k / 37) % 3) - 0.3 * (k % 7);
      x = m.step(x, i, 0.1 + 0.01 * (k % 5), integ ? Integrator::kRk4 : Integrator::kEuler);
      mix(x.q_b_c());
      mix(x.q_cp_c());
      mix(x.q_cs_c());
      mix(m.voltage_v(x));
      const BatteryState d = m.derivative(x, i);
      mix(d(0));
      mix(d(1));
      mix(d(2));
    }
  }
  for (int k = 0; k <= 100; ++k) {
    const double s = k / 100.0;
    mix(m.C_b(s));
    mix(m.C_cp(s));
    mix(m.R_cp(s));
    mix(m.open_circuit_voltage_v(s));
    mix(m.soc(m.state_at_soc(s)));
  }
  EXPECT_EQ(h, 0xd83682b532224370ull);
}

}  // namespace
}  // namespace hilstand
