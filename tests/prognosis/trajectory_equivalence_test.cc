// The batch kernel (prognosis/trajectory_batch.cc) writes Eqs. 1-4 and the
// state derivative again, vectorised and with exp(R_cp2 SOC) carried from step
// to step; src/model/equations.h is the model. Here every shipped battery file,
// and a pack whose C_cp varies with SOC (the kernel's second branch, which no
// shipped file takes), is run both ways on the same demand: the times and SOCs
// the batch reports must equal those of BatteryString to 1e-9, relative.

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include "model/battery_file.h"
#include "model/battery_string.h"
#include "model/equations.h"
#include "prognosis/trajectory_batch.h"
#include "prognosis_fixtures.h"

namespace hilstand {
namespace {

using namespace hilstand::testing;

constexpr double kRelative = 1e-9;
constexpr double kDt = 0.1;

struct Case {
  std::string name;
  BatteryParams pack;
};

std::vector<Case> shipped_and_varying_C_cp() {
  std::vector<Case> cases;
  const std::filesystem::path dir = std::filesystem::path(HILSTAND_SOURCE_DIR) / "profiles/batteries";
  for (const auto& entry : std::filesystem::directory_iterator(dir)) {
    if (entry.path().extension() != ".toml") continue;
    cases.push_back({entry.path().filename().string(), load_battery_file(entry.path().string()).params});
  }
  std::sort(cases.begin(), cases.end(), [](const Case& a, const Case& b) { return a.name < b.name; });
  BatteryParams varying = edge_pack();
  varying.C_cp1_f = 0.5 * varying.C_cp0_f;  // C_cp from 1.5 C_cp0 at SOC 0 to 2.36 C_cp0 when full
  varying.C_cp2 = 1.0;
  cases.push_back({"edge540 with C_cp varying with SOC", varying});
  return cases;
}

// What the batch reports for one trajectory, computed with BatteryString
// (BatteryModel::step per pack) and the batch's own rules: current
// f·P / V + V / R_p held over each step, the cut-off crossing of the lowest
// pack interpolated linearly, the lowest pack SOC at that instant.
TrajectoryOutcome reference(BatteryString s, const PowerDemand& d, double factor, double R_p_ohm, double cutoff_v) {
  double v_prev = s.min_pack_voltage_v();
  auto lowest_soc = [&s] {
    double soc = s.pack_soc(0);
    for (std::size_t k = 1; k < s.size(); ++k) soc = std::min(soc, s.pack_soc(k));
    return soc;
  };
  double soc_prev = lowest_soc();
  if (v_prev <= cutoff_v) return {true, 0.0, soc_prev};
  for (std::size_t k = 0; k + 1 < d.size(); ++k) {
    s.step(factor * d.power_w(k) / s.voltage_v(), R_p_ohm, kDt);
    const double v = s.min_pack_voltage_v(), soc = lowest_soc();
    if (v <= cutoff_v) {
      const double frac = (v_prev - cutoff_v) / (v_prev - v);
      return {true, d.time_s(k) + frac * kDt, soc_prev + frac * (soc - soc_prev)};
    }
    v_prev = v;
    soc_prev = soc;
  }
  return {false, d.end_s(), soc_prev};
}

void expect_relative(double batch, double model, const std::string& what) {
  EXPECT_LE(std::abs(batch - model), kRelative * std::abs(model)) << what << ": batch " << batch << ", model " << model;
}

TEST(TrajectoryBatchEquivalence, EveryShippedPackAndAVaryingCcpPackMatchTheModelEquations) {
  const std::vector<Case> cases = shipped_and_varying_C_cp();
  ASSERT_GE(cases.size(), 6u) << "profiles/batteries/ lost its files";
  std::size_t varying_C_cp = 0;
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    if (c.pack.C_cp1_f != 0.0 && c.pack.C_cp2 != 0.0) ++varying_C_cp;
    BatteryParams weak = c.pack;  // a second, weaker pack: the lowest one decides the cut-off
    weak.q_max_c -= 0.01 * weak.C_max_c;
    weak.R_s_ohm *= 1.2;
    const std::vector<BatteryParams> packs{c.pack, weak};
    // One hour at 1 C from full, to an 85 %-SOC open-circuit cut-off: every
    // pack crosses it before the end. A lighter load (0.2 C) and a resistor
    // across the string give a run that ends with the plan instead.
    const double full_v = 2 * equations::open_circuit_voltage_v(c.pack, 1.0);
    const double one_c_w = c.pack.C_max_c / 3600.0 * full_v;
    const PowerDemand d = constant_demand(one_c_w, 3600.0);
    const double cutoff_v = equations::open_circuit_voltage_v(c.pack, 0.15);
    const double R_p_ohm = 50 * full_v / (c.pack.C_max_c / 3600.0);  // a fiftieth of 1 C
    struct Trajectory {
      double soc0, factor, R_p_ohm;
    };
    const std::vector<Trajectory> trajectories{
        {1.0, 1.0, kNoParasitic}, {0.9, 1.1, kNoParasitic}, {1.0, 0.2, R_p_ohm}, {0.8, 0.95, R_p_ohm}};

    const BatteryString start(packs);
    TrajectoryBatch batch;
    const std::vector<BatteryModel> models{start.model(0), start.model(1)};
    auto fill = [&] {
      batch.reset(models, trajectories.size());
      for (std::size_t i = 0; i < trajectories.size(); ++i) {
        const BatteryString s(packs, trajectories[i].soc0);
        batch.set_state(i, 0, s.state(0));
        batch.set_state(i, 1, s.state(1));
        batch.set_load_factor(i, trajectories[i].factor);
      }
    };
    // One resistance per batch: the two trajectories with a resistor in a second run.
    fill();
    const auto& open = batch.run(0.0, d, kNoParasitic, BatchOptions{kDt, cutoff_v, 1});
    std::vector<TrajectoryOutcome> got(open.begin(), open.begin() + 2);
    fill();
    const auto& loaded = batch.run(0.0, d, R_p_ohm, BatchOptions{kDt, cutoff_v, 1});
    got.insert(got.end(), loaded.begin() + 2, loaded.end());

    std::size_t reached = 0;
    for (std::size_t i = 0; i < trajectories.size(); ++i) {
      const Trajectory& t = trajectories[i];
      const TrajectoryOutcome want = reference(BatteryString(packs, t.soc0), d, t.factor, t.R_p_ohm, cutoff_v);
      const std::string what = "trajectory " + std::to_string(i);
      EXPECT_EQ(got[i].reached_cutoff, want.reached_cutoff) << what;
      expect_relative(got[i].end_time_s, want.end_time_s, what + " end time");
      expect_relative(got[i].soc_at_stop, want.soc_at_stop, what + " lowest SOC at the end");
      reached += want.reached_cutoff ? 1 : 0;
    }
    // Both endings are compared: the cut-off (interpolated) and the plan's end.
    EXPECT_GE(reached, 1u);
    EXPECT_LT(reached, trajectories.size());
  }
  EXPECT_GE(varying_C_cp, 1u) << "the C_cp-varying branch of the kernel was compared on no pack";
}

}  // namespace
}  // namespace hilstand
