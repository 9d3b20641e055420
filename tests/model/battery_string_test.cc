#include "model/battery_string.h"

#include <gtest/gtest.h>

#include "model/battery_file.h"

namespace hilstand {
namespace {

BatteryParams edge() {
  return load_battery_file(std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/edge540-pack.toml").params;
}

TEST(BatteryString, VoltageIsTheSumOfThePacks) {
  BatteryString s({edge(), edge()});
  EXPECT_NEAR(s.voltage_v(), 2 * s.pack_voltage_v(0), 1e-12);
  EXPECT_NEAR(s.voltage_v(), 41.83, 0.01);
}

TEST(BatteryString, ParasiticResistanceAddsVOverRToTheBatteryCurrent) {
  BatteryString s({edge(), edge()});
  const double v = s.voltage_v();
  EXPECT_NEAR(s.step(20.0, 5.0, 0.1), 20.0 + v / 5.0, 1e-12);
  EXPECT_DOUBLE_EQ(s.step(20.0, BatteryString::kOpen, 0.1), 20.0);
}

TEST(BatteryString, PacksWithLessCapacityDischargeFaster) {
  BatteryParams small = edge();
  small.q_max_c -= 1000;
  small.C_max_c -= 1000;
  BatteryString s({edge(), small});
  for (int k = 0; k < 3000; ++k) s.step(30.0, BatteryString::kOpen, 0.1);
  EXPECT_LT(s.pack_soc(1), s.pack_soc(0));
  EXPECT_DOUBLE_EQ(s.min_pack_voltage_v(), s.pack_voltage_v(1));
}

}  // namespace
}  // namespace hilstand
