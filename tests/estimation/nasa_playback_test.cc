// The estimator on real data: NASA's playback of an 18650 cell discharged at a
// constant 8 W (nasa/GSAP example/data/PlaybackScn2Constant.txt, 1 Hz; public
// data beside the repository, the test skips when it is absent), with
// NASA's BatteryCircuit parameters for that cell. Asserted: bounds a physical
// argument supports; the rest is printed.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <string>

#include "common/table.h"
#include "estimation/pack_estimator.h"
#include "model/battery_file.h"
#include "support/shared_data.h"

namespace hilstand {
namespace {

// SOC whose open-circuit voltage is v (bisection; the OCV rises with SOC).
double soc_at_open_circuit_v(const BatteryModel& m, double v) {
  double lo = 0, hi = 1;
  for (int k = 0; k < 60; ++k) {
    const double mid = 0.5 * (lo + hi);
    (m.open_circuit_voltage_v(mid) < v ? lo : hi) = mid;
  }
  return lo;
}

TEST(NasaPlayback, TracksTheMeasuredVoltageAndEndsNearEmpty) {
  const auto path = testing::shared_data(testing::kNasaPlayback);
  if (!path) GTEST_SKIP() << testing::absent(testing::kNasaPlayback);
  const NumericTable data = read_numeric_table(*path);
  const BatteryParams cell =
      load_battery_file(std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/nasa-18650-cell.toml").params;
  const BatteryModel model(cell);
  const std::size_t t_col = data.require_column("Timestamp");
  const std::size_t p_col = data.require_column("power");
  const std::size_t v_col = data.require_column("voltage");
  // Deliberately started full: the first reading (4.10 V at rest) says about
  // 0.92, so the filter must find the SOC itself.
  PackEstimator est(cell, 1.0, default_pack_settings(cell));
  double sum_sq = 0, max_abs_late_v = 0, drawn_c = 0, max_soc_std_late = 0, sum_current_a = 0;
  int fused = 0;
  bool all_finite = true;
  PackEstimate e;
  double previous_t = data.rows.front()[t_col];
  for (const auto& row : data.rows) {
    const double v = row[v_col];
    const double i_a = row[p_col] / v;
    e = est.step({row[t_col], i_a, v});
    drawn_c += i_a * (e.time_s - previous_t);
    previous_t = e.time_s;
    all_finite = all_finite && std::isfinite(e.soc) && std::isfinite(e.soc_std) && e.mean.allFinite();
    if (e.time_s >= 60) max_soc_std_late = std::max(max_soc_std_late, e.soc_std);
    if (!e.fused) continue;
    sum_current_a += i_a;
    sum_sq += e.innovation_v * e.innovation_v;
    ++fused;
    if (e.time_s >= 60) max_abs_late_v = std::max(max_abs_late_v, std::abs(e.innovation_v));
  }
  const double rmse_v = std::sqrt(sum_sq / fused);
  const double mean_current_a = sum_current_a / fused;
  const double soc_start_ocv = soc_at_open_circuit_v(model, data.rows.front()[v_col]);
  const double soc_coulomb = soc_start_ocv - drawn_c / cell.C_max_c;
  std::printf("NASA playback: %zu samples, fused %d, skipped %llu (gate %llu); innovation RMSE %.4f V, "
              "max |innovation| after 60 s %.4f V; at %.0f s SOC %.4f +- %.4f (coulomb count from the "
              "first reading's OCV: %.4f), estimated voltage %.3f V, measured %.3f V\n",
              data.rows.size(), fused, static_cast<unsigned long long>(e.counters.skipped()),
              static_cast<unsigned long long>(e.counters.skipped_gate), rmse_v, max_abs_late_v, e.time_s, e.soc,
              e.soc_std, soc_coulomb, e.voltage_est_v, e.voltage_v);

  EXPECT_TRUE(all_finite);
  // Tracking: the load's ohmic drop, i (R_s + R_cp0), is about 0.27 V here. A
  // filter that follows the voltage must predict it to a tenth of that; a
  // wrong SOC (1 % is ~5-20 mV on this OCV curve) or a missing RC pair would not.
  const double ohmic_drop_v = mean_current_a * (cell.R_s_ohm + cell.R_cp0_ohm);
  EXPECT_LT(rmse_v, 0.1 * ohmic_drop_v);
  // No divergence: after the first minute no fused innovation reaches the ohmic
  // drop, and the SOC uncertainty stays small.
  EXPECT_LT(max_abs_late_v, 0.5 * ohmic_drop_v);
  EXPECT_LT(max_soc_std_late, 0.05);
  EXPECT_LT(e.counters.skipped(), data.rows.size() / 20);
  // Near empty: the cell delivered 80 % of C_max from a start the OCV puts at
  // ~0.92, so coulomb counting leaves at most ~0.11; NASA takes the end of
  // discharge at 2780 s, 42 s (~1.4 % SOC) later. The estimate must be below
  // the coulomb count (plus 2 %) and not below empty by more than 2 %.
  EXPECT_EQ(e.time_s, 2738.0);
  EXPECT_LT(e.soc, soc_coulomb + 0.02);
  EXPECT_GT(e.soc, -0.02);
}

}  // namespace
}  // namespace hilstand
