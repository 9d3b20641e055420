#include "prognosis/predictor.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>

#include <cmath>
#include <vector>

#include "prognosis_fixtures.h"
#include "prognosis/trajectory_batch.h"

namespace hilstand {
namespace {

using namespace hilstand::testing;

// The batch must run the very equations of the model: one trajectory of the
// batch against BatteryString (BatteryModel::step per pack) on the same demand.
// The kernel integrates with forward Euler only: a predictor asked for
// anything it does not implement refuses at construction, saying what it takes.
TEST(Predictor, RefusesASettingItDoesNotImplement) {
  auto message = [](PredictorOptions o) {
    try {
      Predictor p(o);
      return std::string();
    } catch (const std::invalid_argument& e) {
      return std::string(e.what());
    }
  };
  EXPECT_EQ(message({}), "");  // the defaults: Euler at 0.1 s, as the paper
  PredictorOptions rk4;
  rk4.integrator = Integrator::kRk4;
  EXPECT_NE(message(rk4).find("forward Euler only"), std::string::npos) << message(rk4);
  PredictorOptions no_step;
  no_step.dt_s = 0;
  EXPECT_NE(message(no_step).find("dt_s"), std::string::npos);
  PredictorOptions no_cutoff;
  no_cutoff.cutoff_v = std::nan("");
  EXPECT_NE(message(no_cutoff).find("cut-off"), std::string::npos);
  PredictorOptions unknown;
  unknown.combination = static_cast<SigmaCombination>(7);
  EXPECT_NE(message(unknown).find("combines sigma points"), std::string::npos);
}

TEST(TrajectoryBatch, RunsTheModelEquationsOfTheString) {
  const PowerDemand d = sample_plan_demand();
  BatteryParams weak = edge_pack();
  weak.q_max_c -= 400;
  weak.C_max_c -= 400;
  BatteryString truth({edge_pack(), weak});
  fly(truth, d, 200.0, 1.0, 10.0);
  BatteryString start({edge_pack(), weak});
  start.set_state(0, truth.state(0));
  start.set_state(1, truth.state(1));
  // Continue the truth to the end and compare with the batch from 200 s.
  for (long k = 2000; k < 8100; ++k) truth.step(d.power_w(static_cast<std::size_t>(k)) / truth.voltage_v(), 10.0, 0.1);

  TrajectoryBatch batch;
  const std::vector<BatteryModel> models{start.model(0), start.model(1)};
  batch.reset(models, 1);
  batch.set_state(0, 0, start.state(0));
  batch.set_state(0, 1, start.state(1));
  const auto& out = batch.run(200.0, d, 10.0, BatchOptions{});
  ASSERT_FALSE(out[0].reached_cutoff);
  EXPECT_DOUBLE_EQ(out[0].end_time_s, 810.0);
  EXPECT_NEAR(out[0].soc_at_stop, truth.pack_soc(1), 1e-9);  // the weak pack is the lowest
  EXPECT_LT(truth.pack_soc(1), truth.pack_soc(0));
}

// The crossing of 17 V is interpolated linearly between the two steps around it.
TEST(TrajectoryBatch, InterpolatesTheCrossingWithinTheStep) {
  const PowerDemand d = constant_demand(1500.0, 2000.0);
  BatteryString s({edge_pack(), edge_pack()});
  double t = 0, v_prev = s.min_pack_voltage_v(), t_prev = 0;
  while (s.min_pack_voltage_v() > 17.0) {
    v_prev = s.min_pack_voltage_v();
    t_prev = t;
    s.step(1500.0 / s.voltage_v(), kNoParasitic, 0.1);
    t += 0.1;
  }
  const double v_now = s.min_pack_voltage_v();
  const double expected_s = t_prev + 0.1 * (v_prev - 17.0) / (v_prev - v_now);

  TrajectoryBatch batch;
  const std::vector<BatteryModel> models{s.model(0), s.model(1)};
  batch.reset(models, 1);
  const BatteryString full({edge_pack(), edge_pack()});
  batch.set_state(0, 0, full.state(0));
  batch.set_state(0, 1, full.state(1));
  const auto& out = batch.run(0.0, d, kNoParasitic, BatchOptions{});
  ASSERT_TRUE(out[0].reached_cutoff);
  EXPECT_NEAR(out[0].end_time_s, expected_s, 1e-6);
  EXPECT_GT(out[0].end_time_s, t_prev);
  EXPECT_LT(out[0].end_time_s, t_prev + 0.1);
  // Off the step grid: a non-interpolating predictor would report t_prev or t_prev + 0.1.
  EXPECT_GT(std::min(out[0].end_time_s - t_prev, t_prev + 0.1 - out[0].end_time_s), 1e-4);
}

TEST(TrajectoryBatch, OutcomesKeepTheirIndicesWhenTrajectoriesFinishOutOfOrder) {
  const PowerDemand d = constant_demand(1200.0, 3000.0);
  const BatteryString s({edge_pack(), edge_pack()});
  TrajectoryBatch batch;
  const std::vector<BatteryModel> models{s.model(0), s.model(1)};
  const double factors[] = {1.0, 1.6, 0.2, 1.3};
  batch.reset(models, 4);
  for (std::size_t i = 0; i < 4; ++i) {
    batch.set_state(i, 0, s.state(0));
    batch.set_state(i, 1, s.state(1));
    batch.set_load_factor(i, factors[i]);
  }
  const auto& out = batch.run(0.0, d, kNoParasitic, BatchOptions{});
  EXPECT_TRUE(out[1].reached_cutoff);
  EXPECT_FALSE(out[2].reached_cutoff);  // 240 W for 3000 s: 0.2 of the capacity
  EXPECT_LT(out[1].end_time_s, out[3].end_time_s);
  EXPECT_LT(out[3].end_time_s, out[0].end_time_s);
}

// Blocks of trajectories spread over threads give the same outcomes, bit for
// bit, as one thread: a batch of several blocks with a spread of load factors,
// so trajectories reach the cut-off at different times in every block.
TEST(TrajectoryBatch, ThreadsDoNotChangeTheOutcomes) {
  const PowerDemand d = sample_plan_demand();
  const BatteryString s({edge_pack(), edge_pack()}, 0.8);
  const std::vector<BatteryModel> models{s.model(0), s.model(1)};
  const std::size_t n = 1000;  // 7 full blocks and a part
  auto run = [&](unsigned threads) {
    TrajectoryBatch batch;
    batch.reset(models, n);
    for (std::size_t i = 0; i < n; ++i) {
      for (std::size_t k = 0; k < 2; ++k) {
        BatteryState x = s.state(k);
        x.q_b_c() -= static_cast<double>((i * 37 + k * 11) % 200);  // up to 200 C less charge
        batch.set_state(i, k, x);
      }
      batch.set_load_factor(i, 0.7 + 0.6 * static_cast<double>((i * 7919) % n) / static_cast<double>(n));
    }
    return batch.run(0.0, d, 20.0, BatchOptions{0.1, 17.0, threads});
  };
  const std::vector<TrajectoryOutcome> one = run(1), three = run(3);
  ASSERT_EQ(one.size(), n);
  std::size_t reached = 0;
  for (std::size_t i = 0; i < n; ++i) {
    reached += one[i].reached_cutoff ? 1 : 0;
    EXPECT_EQ(one[i].reached_cutoff, three[i].reached_cutoff) << i;
    EXPECT_EQ(one[i].end_time_s, three[i].end_time_s) << i;
    EXPECT_EQ(one[i].soc_at_stop, three[i].soc_at_stop) << i;
  }
  EXPECT_GT(reached, n / 10);  // the comparison covers trajectories stopped mid-plan...
  EXPECT_LT(reached, n - n / 10);  // ...and ones that finished it
}

// src/model/README.md's plausibility table, two default packs from full charge on the
// sample plan: SOC at end 0.33 nominal, 0.55 / 0.11 at -30 % / +30 %; with R_p
// from 200 s, 0.23 (10 ohm), 0.13 (5 ohm), and 17 V at about 360 s (1 ohm).
// The README quotes two digits; the tolerances are its rounding plus a little.
TEST(Predictor, ReproducesTheReferenceSheetFromAFullKnownState) {
  const PowerDemand d = sample_plan_demand();
  const BatteryString full({edge_pack(), edge_pack()});
  Predictor p;
  const Prediction pr = p.predict(0.0, exact_packs(full), d);
  EXPECT_EQ(pr.trajectories, 3u);  // one state, three load cases
  EXPECT_NEAR(pr.soc_at_end.median, 0.33, 0.01);
  EXPECT_NEAR(pr.soc_at_end.max, 0.55, 0.01);
  EXPECT_NEAR(pr.soc_at_end.min, 0.11, 0.01);
  EXPECT_EQ(pr.verdict, Verdict::kSafe);
  EXPECT_DOUBLE_EQ(pr.end_time_s.min, 810.0);  // the README: +30 % never reaches 17 V

  const std::pair<double, double> completes[] = {{10.0, 0.23}, {5.0, 0.13}};
  for (auto [R_p_ohm, soc_end] : completes) {
    BatteryString s({edge_pack(), edge_pack()});
    fly(s, d, 200.0);
    const Prediction q = p.predict(200.0, exact_packs(s), d, R_p_ohm);
    EXPECT_NEAR(q.soc_at_end.median, soc_end, 0.01) << R_p_ohm << " ohm";
    EXPECT_DOUBLE_EQ(q.end_time_s.median, 810.0) << R_p_ohm << " ohm";
  }
  BatteryString s({edge_pack(), edge_pack()});
  fly(s, d, 200.0);
  const Prediction q = p.predict(200.0, exact_packs(s), d, 1.0);
  EXPECT_NEAR(q.end_time_s.median, 360.0, 5.0);
  EXPECT_EQ(q.verdict, Verdict::kUnsafe);  // even the -30 % load reaches 17 V
  EXPECT_DOUBLE_EQ(q.soc_at_end.max, 0.0);
  EXPECT_GT(q.soc_at_stop.min, 0.2);  // charge stranded below 17 V at ~38 A of parasitic draw
}

TEST(Predictor, VerdictIsSafeUncertainOrUnsafeByHowManyTrajectoriesReachCutoff) {
  const PowerDemand d = sample_plan_demand();
  Predictor p;
  auto at_soc = [&](double soc) {
    BatteryString s({edge_pack(), edge_pack()}, soc);
    return p.predict(0.0, exact_packs(s), d);
  };
  const Prediction safe = at_soc(1.0), uncertain = at_soc(0.85), unsafe = at_soc(0.3);
  EXPECT_EQ(safe.verdict, Verdict::kSafe);
  EXPECT_EQ(safe.reached_cutoff, 0u);
  EXPECT_EQ(uncertain.verdict, Verdict::kUncertain);
  EXPECT_GT(uncertain.reached_cutoff, 0u);
  EXPECT_LT(uncertain.reached_cutoff, uncertain.trajectories);
  EXPECT_LT(uncertain.end_time_s.min, 810.0);
  EXPECT_DOUBLE_EQ(uncertain.end_time_s.max, 810.0);
  EXPECT_EQ(unsafe.verdict, Verdict::kUnsafe);
  EXPECT_EQ(unsafe.reached_cutoff, unsafe.trajectories);
  EXPECT_LT(unsafe.end_time_s.max, 810.0);
  EXPECT_EQ(to_string(uncertain.verdict), "uncertain");
}

// A standard scaled-UKF sigma set (n = 3, alpha = 1, kappa = 0): the belief
// recovers the mean and covariance it was built from.
TEST(Predictor, BeliefFromSigmaPointsRecoversMeanAndCovariance) {
  const BatteryModel m(edge_pack());
  const BatteryState mean = m.state_at_soc(0.7);
  Eigen::Matrix3d P;
  P << 4e4, 10, -5, 10, 25, 1, -5, 1, 36;
  const double n = 3, lambda = 0.0;
  const Eigen::Matrix3d L = ((n + lambda) * P).llt().matrixL();
  std::vector<BatteryState> chi{mean};
  std::vector<double> w{lambda / (n + lambda)};
  for (int sign : {1, -1}) {
    for (int c = 0; c < 3; ++c) {
      chi.emplace_back(mean + sign * L.col(c));
      w.push_back(1.0 / (2 * (n + lambda)));
    }
  }
  const PackBelief b = belief_from_sigma_points(m, chi, w);
  EXPECT_NEAR((b.mean - mean).norm(), 0.0, 1e-8);
  EXPECT_NEAR((b.covariance - P).norm(), 0.0, 1e-6);
}

// Each pack's sigma points with the other at its mean: 1 + 2 x 6 combinations;
// the spread of SOC at end follows the pack with the wider belief.
TEST(Predictor, CombinesEachPacksSigmaPointsWithTheOtherPackAtItsMean) {
  const PowerDemand d = constant_demand(500.0, 810.0);  // every trajectory completes
  const BatteryModel m(edge_pack());
  auto belief = [&](double soc_std) {
    const BatteryState mean = m.state_at_soc(0.95);
    std::vector<BatteryState> chi{mean};
    std::vector<double> w{0.0};
    const double dq = std::sqrt(3.0) * soc_std * m.params().C_max_c;
    for (int sign : {1, -1}) {
      for (int c = 0; c < 3; ++c) {
        BatteryState x = mean;
        x(c) += sign * (c == 0 ? dq : 1.0);
        chi.push_back(x);
        w.push_back(1.0 / 6.0);
      }
    }
    return belief_from_sigma_points(m, chi, w);
  };
  const std::vector<PackBelief> tight{belief(0.001), belief(0.001)};
  const std::vector<PackBelief> one_wide{belief(0.05), belief(0.001)};
  Predictor p;
  const Prediction a = p.predict(0.0, tight, d);
  const Prediction b = p.predict(0.0, one_wide, d);
  EXPECT_EQ(a.trajectories, 3u * 13u);
  EXPECT_NEAR(a.soc_at_end.median, b.soc_at_end.median, 1e-12);  // same means
  EXPECT_LT(b.soc_at_end.min, a.soc_at_end.min - 0.05);          // -sqrt(3) x 5 % on the wide pack
  Predictor paired(PredictorOptions{.combination = SigmaCombination::kPaired});
  EXPECT_EQ(paired.predict(0.0, tight, d).trajectories, 3u * 7u);
}

TEST(Predictor, APredictionAtTheEndOfThePlanReportsThePresentState) {
  const PowerDemand d = sample_plan_demand();
  BatteryString s({edge_pack(), edge_pack()});
  fly(s, d, 810.0);
  Predictor p;
  const Prediction pr = p.predict(810.0, exact_packs(s), d);
  EXPECT_EQ(pr.verdict, Verdict::kSafe);
  EXPECT_NEAR(pr.soc_at_end.min, s.pack_soc(0), 1e-12);
  EXPECT_NEAR(pr.soc_at_end.max, s.pack_soc(0), 1e-12);
}

}  // namespace
}  // namespace hilstand
