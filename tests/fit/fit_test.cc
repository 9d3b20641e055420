// The fit on data the model makes with known parameters and sensor noise:
// what it recovers, what it says about its uncertainty, what it flags.

#include "fit/fit.h"

#include <gtest/gtest.h>

#include <cmath>

#include "common/error.h"
#include "model/battery_file.h"
#include "simulated_runs.h"

namespace hilstand::fit {
namespace {

using testing::edge_pack;
using testing::flight_like_current_a;
using testing::ten_hz_times;

const ParamResult& result_of(const FitResult& r, Param p) {
  for (const auto& pr : r.params) {
    if (pr.param == p) return pr;
  }
  throw std::runtime_error("parameter not in the fit");
}

// The paper's per-pack case on an 810 s run at 10 Hz: the pack's true q_max
// and R_s differ from the file's; everything else is the file's. (q_max cannot
// be much below the file's: C_max <= q_max, and the file has 1 % to spare; nor
// much above it: the open-circuit voltage must rise with SOC, which caps q_max
// about 0.3 % above the file's for this C_b.)
TEST(PerPackFit, RecoversQmaxWithinHalfAPercentAndRsWithinThreePercent) {
  const BatteryParams nominal = edge_pack();
  for (const auto& [q_factor, r_factor] : {std::pair{1.002, 1.2}, std::pair{0.995, 0.85}}) {
    BatteryParams truth = nominal;
    truth.q_max_c *= q_factor;
    truth.R_s_ohm *= r_factor;
    const auto t = ten_hz_times(810.0);
    const DataSet d = synthetic_data_set("pack", truth, t, flight_like_current_a(t), 1.0, 0.01, 0.05, 7);
    const FitResult r = fit({d}, nominal, FitOptions{});
    ASSERT_TRUE(r.solver.usable) << r.solver.brief;
    EXPECT_NEAR(r.fitted.q_max_c / truth.q_max_c, 1.0, 0.005);
    EXPECT_NEAR(r.fitted.R_s_ohm / truth.R_s_ohm, 1.0, 0.03);
    EXPECT_LT(r.rmse_v, 0.012);  // the sensor noise, 10 mV
    EXPECT_LT(r.rmse_v, r.start_rmse_v);
    // The 1-sigma is honest: the truth within 4 sigma, and the sigma small.
    const auto& q = result_of(r, Param::kQMax);
    const auto& rs = result_of(r, Param::kRs);
    EXPECT_TRUE(q.identifiable) << q.why;
    EXPECT_TRUE(rs.identifiable) << rs.why;
    EXPECT_LT(std::abs(q.fitted - truth.q_max_c), 4 * q.sigma + 1e-9 * truth.q_max_c);
    EXPECT_LT(std::abs(rs.fitted - truth.R_s_ohm), 4 * rs.sigma);
    EXPECT_LT(q.sigma / q.fitted, 0.005);
  }
}

TEST(PerPackFit, IsExactOnNoiselessData) {
  const BatteryParams nominal = edge_pack();
  BatteryParams truth = nominal;
  truth.q_max_c *= 0.995;  // C_max <= q_max: the file's q_max is 1 % above its C_max
  truth.R_s_ohm *= 0.85;
  const auto t = ten_hz_times(810.0);
  const DataSet d = synthetic_data_set("pack", truth, t, flight_like_current_a(t), 1.0, 0.0, 0.0, 7);
  const FitResult r = fit({d}, nominal, FitOptions{});
  EXPECT_NEAR(r.fitted.q_max_c / truth.q_max_c, 1.0, 1e-7) << r.solver.brief;
  EXPECT_NEAR(r.fitted.R_s_ohm / truth.R_s_ohm, 1.0, 1e-6) << r.solver.brief;
  EXPECT_LT(r.rmse_v, 1e-6);
}

TEST(PerPackFit, FindsAnUnknownInitialSoc) {
  const BatteryParams nominal = edge_pack();
  BatteryParams truth = nominal;
  truth.R_s_ohm *= 1.1;
  const auto t = ten_hz_times(600.0);
  DataSet d = synthetic_data_set("pack", truth, t, flight_like_current_a(t), 0.9, 0.005, 0.0, 3);
  d.initial_soc.reset();
  FitOptions o;
  o.free = {Param::kRs};
  const FitResult r = fit({d}, nominal, o);
  EXPECT_NEAR(r.sets[0].initial_soc, 0.9, 0.005);
  EXPECT_TRUE(r.sets[0].initial_soc_free);
  EXPECT_GT(r.sets[0].initial_soc_sigma, 0.0);
  EXPECT_NEAR(r.fitted.R_s_ohm / truth.R_s_ohm, 1.0, 0.03);
}

// The chemistry case: every parameter free, from two discharges at once,
// starting from a set that is off in most of them.
TEST(FullFit, ReducesTheRmseAndRespectsTheBounds) {
  const BatteryParams truth = edge_pack();
  BatteryParams start = truth;
  start.C_b1_f *= 1.03;
  start.C_b3_f *= 0.9;
  start.R_s_ohm *= 1.4;
  start.C_s_f *= 0.7;
  start.R_cp0_ohm *= 1.3;
  start.C_cp0_f *= 1.5;
  const auto t = ten_hz_times(800.0, 1.0);  // down to SOC 0.4 and 0.45
  const DataSet a = synthetic_data_set("pulses", truth, t, flight_like_current_a(t), 1.0, 0.005, 0.02, 11);
  std::vector<double> constant(t.size(), 15.0);
  const DataSet b = synthetic_data_set("constant", truth, t, constant, 0.95, 0.005, 0.02, 12);
  FitOptions o;
  o.free = all_params();
  const FitResult r = fit({a, b}, start, o);
  ASSERT_TRUE(r.solver.usable) << r.solver.brief;
  EXPECT_LT(r.rmse_v, 0.5 * r.start_rmse_v) << r.solver.brief << " start RMSE " << r.start_rmse_v;
  EXPECT_LT(r.rmse_v, 0.008);
  EXPECT_TRUE(r.problems.empty());
  EXPECT_TRUE(check_params(r.fitted).empty());
  EXPECT_LE(r.fitted.C_max_c, r.fitted.q_max_c);
  // The order of the time constants is the start's: R_s C_s the slower.
  const BatteryModel m(r.fitted);
  for (double soc : {0.0, 0.5, 1.0}) EXPECT_GT(r.fitted.R_s_ohm * r.fitted.C_s_f, m.R_cp(soc) * m.C_cp(soc));
  ASSERT_EQ(r.sets.size(), 2u);
  EXPECT_EQ(r.params.size(), kParamCount);
}

// R_self of 13.8 kohm draws 1.5 mA beside amperes of load: on a short
// discharge it changes the voltage by far less than the noise.
TEST(Identifiability, FlagsSelfDischargeOnAShortDischarge) {
  const BatteryParams truth = edge_pack();
  const auto t = ten_hz_times(300.0);
  const DataSet d = synthetic_data_set("short", truth, t, flight_like_current_a(t), 1.0, 0.01, 0.05, 5);
  FitOptions o;
  o.free = {Param::kQMax, Param::kRs, Param::kRself};
  const FitResult r = fit({d}, truth, o);
  EXPECT_FALSE(result_of(r, Param::kRself).identifiable);
  EXPECT_FALSE(result_of(r, Param::kRself).why.empty());
  EXPECT_TRUE(result_of(r, Param::kRs).identifiable) << result_of(r, Param::kRs).why;
}

// Under a constant current C_s only shows in the first seconds' transient;
// with the current on from before the first row and nothing changing, R_s and
// C_s trade off.
TEST(Identifiability, FlagsSeriesCapacitanceWithoutCurrentSteps) {
  const BatteryParams truth = edge_pack();
  const auto t = ten_hz_times(400.0);
  std::vector<double> constant(t.size(), 20.0);
  DataSet d = synthetic_data_set("constant", truth, t, constant, 1.0, 0.01, 0.0, 9);
  // Drop the first minute: the RC pairs are then at their steady state, so
  // the data hold no transient at all.
  const std::size_t skip = 600;
  d.time_s.erase(d.time_s.begin(), d.time_s.begin() + skip);
  d.current_a.erase(d.current_a.begin(), d.current_a.begin() + skip);
  d.voltage_v.erase(d.voltage_v.begin(), d.voltage_v.begin() + skip);
  d.initial_soc.reset();
  d.rest_at_start = false;
  FitOptions o;
  o.free = {Param::kRs, Param::kCs};
  const FitResult r = fit({d}, truth, o);
  EXPECT_FALSE(result_of(r, Param::kCs).identifiable);
  EXPECT_FALSE(result_of(r, Param::kCs).why.empty());
}

TEST(Identifiability, FlagsCoefficientsThatStartAtZeroAndStayInvisible) {
  // C_cp2 multiplies SOC inside exp() with C_cp1 = 0: it has no effect at all.
  const BatteryParams truth = edge_pack();
  const auto t = ten_hz_times(200.0);
  const DataSet d = synthetic_data_set("short", truth, t, flight_like_current_a(t), 1.0, 0.01, 0.0, 2);
  FitOptions o;
  o.free = {Param::kRs, Param::kCcp2};
  const FitResult r = fit({d}, truth, o);
  EXPECT_FALSE(result_of(r, Param::kCcp2).identifiable);
  EXPECT_TRUE(r.covariance_rank_deficient);
  EXPECT_NE(result_of(r, Param::kCcp2).why.find("rank-deficient"), std::string::npos);
}

TEST(FitInput, ARepeatedTimeIsAZeroStepAndItsRowStillCounts) {
  // Rows at 0, 1, 1, 2 s (a step change logged at 1 s): the zero step leaves the
  // state as it was, and the last row's voltage is the one the 0, 1, 2 s series gives.
  const BatteryParams p = edge_pack();
  DataSet d;
  d.name = "repeated";
  d.time_s = {0, 1, 1, 2};
  d.current_a = {10, 10, 30, 30};
  const BatteryState x0 = initial_state(p, d);
  const std::vector<double> v = simulate_voltage(p, d.time_s, d.current_a, x0);
  const std::vector<double> plain = simulate_voltage(p, {0, 1, 2}, {10, 10, 30}, x0);
  ASSERT_EQ(v.size(), 4u);
  EXPECT_DOUBLE_EQ(v[2], v[1]);
  EXPECT_DOUBLE_EQ(v[3], plain[2]);
  // And the fit takes the set: the repeated row's voltage is a residual like any other.
  d.voltage_v = v;
  FitOptions o;
  o.free = {Param::kQMax};
  const FitResult r = fit({d}, p, o);
  EXPECT_TRUE(std::isfinite(r.rmse_v));
}

TEST(FitInput, RejectsWhatCannotBeFitted) {
  const BatteryParams p = edge_pack();
  DataSet d;
  d.name = "empty";
  EXPECT_THROW(fit({d}, p, FitOptions{}), InputError);
  d.time_s = {0, 1, 0.5};
  d.current_a = {1, 1, 1};
  d.voltage_v = {20, 20, 20};
  EXPECT_THROW(fit({d}, p, FitOptions{}), InputError);  // time goes back
  d.time_s = {0, 1, 2};
  d.initial_soc = 1.5;
  EXPECT_THROW(fit({d}, p, FitOptions{}), InputError);
  EXPECT_THROW(fit({}, p, FitOptions{}), InputError);
  EXPECT_THROW(parse_free_list("q_max,R_x"), InputError);
  EXPECT_THROW(parse_free_list("q_max,q_max"), InputError);
  EXPECT_EQ(parse_free_list("q_max, R_s").size(), 2u);
  EXPECT_EQ(parse_free_list("all").size(), kParamCount);
}

}  // namespace
}  // namespace hilstand::fit
