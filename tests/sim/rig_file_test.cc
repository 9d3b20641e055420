// Rig files, without sockets: the shipped stand loads as the paper describes
// it, and every mistake in a rig file is reported at once with file:line:column.

#include "sim/rig_file.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/error.h"
#include "model/battery_file.h"
#include "sim_fixture.h"

namespace hilstand::simtest {
namespace {

using ::testing::HasSubstr;

TEST(RigFile, TheShippedStandHasTwoPackStringsAndThePapersResistorBank) {
  const sim::RigConfig rig = sim::load_rig_file(stand_rig());
  const BatteryParams base = load_battery_file(source_path("profiles/batteries/edge540-pack.toml")).params;
  ASSERT_EQ(rig.channels.size(), 2u);
  for (const auto& ch : rig.channels) {
    ASSERT_EQ(ch.packs.size(), 2u);
    ASSERT_EQ(ch.relays.size(), 3u);
    EXPECT_DOUBLE_EQ(ch.relays[0].resistance_ohm, 10.0);
    EXPECT_DOUBLE_EQ(ch.relays[1].resistance_ohm, 5.0);
    EXPECT_DOUBLE_EQ(ch.relays[2].resistance_ohm, 1.0);
    EXPECT_DOUBLE_EQ(ch.packs[0].min_voltage_v, 16.5);  // the cycler backstop under the 17 V software cut-off
  }
  // Per-pack deviations of q_max and R_s only (paper Section 3).
  EXPECT_DOUBLE_EQ(rig.channels[0].packs[0].params.q_max_c, base.q_max_c * 1.002);
  EXPECT_DOUBLE_EQ(rig.channels[0].packs[1].params.R_s_ohm, base.R_s_ohm * 1.05);
  EXPECT_DOUBLE_EQ(rig.channels[0].packs[1].params.C_s_f, base.C_s_f);
  EXPECT_DOUBLE_EQ(rig.watchdog.count(), 2.0);
  EXPECT_DOUBLE_EQ(rig.noise.current_a, 0.005);
}

TEST(RigFile, ReportsEveryProblemWithFileLineAndColumn) {
  const std::string text = one_channel_rig(1.0, 2.0) +
                           "[[channel]]\n"
                           "[[channel.pack]]\nbattery = \"nowhere.toml\"\n"
                           "[[channel.relay]]\nrelay = 3\nresistance = { value = 1, unit = \"ohm\" }\n"
                           "[[fault]]\nkind = \"explode\"\nat = { value = 1, unit = \"s\" }\n";
  try {
    sim::parse_rig_file("/tmp/rig-errors.toml", text);
    FAIL() << "a bad rig file was accepted";
  } catch (const InputError& e) {
    const std::string what = e.what();
    EXPECT_THAT(what, HasSubstr("nowhere.toml"));
    EXPECT_THAT(what, HasSubstr("relay 3 is already used"));
    EXPECT_THAT(what, HasSubstr("unknown fault kind \"explode\""));
    EXPECT_THAT(what, ::testing::ContainsRegex("/tmp/rig-errors.toml:[0-9]+:[0-9]+: relay 3"));
  }
}

}  // namespace
}  // namespace hilstand::simtest
