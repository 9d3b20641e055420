// Generalization, measured (src/fit/README.md, "Held-out figures"): the NASA
// 18650 cell's playback discharge fitted on part and predicted on the rest,
// and simulated discharges fitted at one load and predicted at others. Each
// prints its figure; the bounds are generous, the README states the figures.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "data/recording.h"
#include "fit/fit.h"
#include "fit/held_out.h"
#include "model/battery_file.h"
#include "support/shared_data.h"

namespace hilstand::fit {
namespace {

const std::string kCell = std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/nasa-18650-cell.toml";

DataSet nasa_playback() {
  data::Recording r = data::read_recording(testing::shared_data_path(testing::kNasaPlayback));
  DataSet d;
  d.name = "PlaybackScn2Constant";
  d.time_s = r.time_s;
  d.current_a = data::current_or_from_power(r);
  d.voltage_v = r.voltage_v;
  return d;
}

TEST(Generalization, NasaCellFittedOnTheFirstSixtyPercentPredictsTheRest) {
  if (!testing::shared_data(testing::kNasaPlayback)) GTEST_SKIP() << testing::absent(testing::kNasaPlayback);
  const BatteryParams start = load_battery_file(kCell).params;
  FitOptions o;
  o.free = all_params();
  const HeldOutCase c = hold_out_tail(nasa_playback(), start, o, 0.6);
  FitOptions soc_only;
  soc_only.free = {};
  const HeldOutCase base = hold_out_tail(nasa_playback(), start, soc_only, 0.6);
  std::printf("NASA cell, first 60 %%: fit %.1f mV, held-out %.1f mV (start's parameters: %.1f mV held out)\n",
              1e3 * c.fit_rmse_v, 1e3 * c.held_out_rmse_v, 1e3 * base.held_out_rmse_v);
  EXPECT_LT(c.fit_rmse_v, base.fit_rmse_v);
  EXPECT_TRUE(c.result.problems.empty());
  EXPECT_LT(c.held_out_rmse_v, 0.1);
}

// The open-circuit curve and the resistances free (q_max, C_max, the time
// constants and R_self held): with every parameter free the fit follows the
// blocks it sees and misses the others by far more (src/fit/README.md).
TEST(Generalization, NasaCellFittedOnAlternateBlocksPredictsTheOthersWithinThirtyMillivolts) {
  if (!testing::shared_data(testing::kNasaPlayback)) GTEST_SKIP() << testing::absent(testing::kNasaPlayback);
  const BatteryParams start = load_battery_file(kCell).params;
  FitOptions o;
  o.free = parse_free_list("C_b0,C_b1,C_b2,C_b3,R_s,R_cp0,R_cp1");
  const HeldOutCase c = hold_out_alternate_blocks(nasa_playback(), start, o, 10);
  std::printf("NASA cell, alternate blocks of 10: fit %.1f mV, held-out %.1f mV\n", 1e3 * c.fit_rmse_v,
              1e3 * c.held_out_rmse_v);
  EXPECT_LT(c.held_out_rmse_v, 0.030);
  EXPECT_TRUE(c.result.problems.empty());
}

TEST(Generalization, SimulatedCellFittedOnPulsesPredictsConstantCurrentDischarges) {
  const BatteryParams start = load_battery_file(kCell).params;
  BatteryParams truth = start;
  truth.q_max_c *= 0.97;
  truth.R_s_ohm *= 1.3;
  truth.R_cp0_ohm *= 0.8;
  truth.C_cp0_f *= 1.4;
  auto pulses = [](double t) { return std::fmod(t, 90.0) < 30.0 ? 3.0 : 0.5; };
  const DataSet p = simulated_discharge("pulses", truth, pulses, 1.0, 3.2, 20000, 1.0, 0.005, 0.005, 3);
  const DataSet c1 = simulated_discharge("1 A", truth, [](double) { return 1.0; }, 1.0, 3.2, 20000, 1.0, 0.005, 0.005, 1);
  const DataSet c2 = simulated_discharge("2 A", truth, [](double) { return 2.0; }, 2.0, 3.2, 20000, 1.0, 0.005, 0.005, 2);
  FitOptions o;
  o.free = all_params();
  const HeldOutCase c = hold_out_sets({p}, {c1, c2}, start, o);
  std::printf("simulated cell, fit on pulses: fit %.1f mV, held-out 1 A and 2 A %.1f mV\n", 1e3 * c.fit_rmse_v,
              1e3 * c.held_out_rmse_v);
  EXPECT_LT(c.fit_rmse_v, 0.0065);
  EXPECT_LT(c.held_out_rmse_v, 0.030);
}

}  // namespace
}  // namespace hilstand::fit
