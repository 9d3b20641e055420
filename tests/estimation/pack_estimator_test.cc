// The pack SOC estimator on simulated flights where the truth is known: two
// Edge-540T packs in series (BatteryString, the rig's physics), a flight-like
// 10 Hz load, seeded Gaussian noise on the measured current and voltages.

#include "estimation/pack_estimator.h"

#include <gtest/gtest.h>

#include <boost/math/distributions/chi_squared.hpp>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <random>
#include <vector>

#include "model/battery_file.h"
#include "model/battery_string.h"

namespace hilstand {
namespace {

constexpr double kDt = 0.1;
constexpr double kFlightS = 810.0;

BatteryParams edge() {
  return load_battery_file(std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/edge540-pack.toml").params;
}

// Packs B1 and B2: the paper identifies only q_max and R_s per pack.
std::vector<BatteryParams> packs() {
  BatteryParams b1 = edge();
  BatteryParams b2 = edge();
  b2.q_max_c -= 600;
  b2.C_max_c -= 600;
  b2.R_s_ohm *= 1.2;
  return {b1, b2};
}

// The sample flight's shape (src/demand/README.md) as string
// current: climb rising to ~32 A, cruise segments at 19 / 29 / 18 A, landing
// falling to ~8 A, with 10 Hz motor ripple.
double flight_current_a(double t_s, std::mt19937& rng) {
  std::normal_distribution<double> ripple(0.0, 1.5);
  double base = 0;
  if (t_s < 60) base = 15.0 + 17.0 * t_s / 60.0;
  else if (t_s < 325) base = 19.0;
  else if (t_s < 550) base = 29.0;
  else if (t_s < 690) base = 18.0;
  else base = 15.0 - 7.0 * (t_s - 690.0) / 120.0;
  return std::max(0.0, base + ripple(rng));
}

struct Scenario {
  double true_soc0 = 0.95;
  double filter_soc0 = 0.75;
  unsigned seed = 1;
  double current_noise_a = 0.0;   // on the measured current; 0: use the filter's setting
  bool truth_process_noise = false;  // add the filter's random-walk Q to the truth
  // Corrupts pack 0's measured voltage: (time, clean measured value) -> reported value.
  std::function<double(double, double)> fault;
};

struct Trace {
  std::vector<double> time_s;
  std::vector<double> current_a;      // true battery current over the step ending at time_s
  std::vector<double> soc_error[2];   // estimate - truth
  std::vector<double> soc_std[2];
  std::vector<double> nees[2];        // e' P^-1 e, 3 dof
  std::vector<double> nis[2];         // NaN when not computed
  std::vector<double> innovation_v[2];
  UkfCounters counters[2];
};

Trace run(const Scenario& sc) {
  const std::vector<BatteryParams> p = packs();
  BatteryString truth(p, sc.true_soc0);
  std::vector<PackEstimator> est;
  for (const auto& bp : p) est.emplace_back(bp, sc.filter_soc0, default_pack_settings(bp));
  const PackEstimatorSettings& s0 = est[0].settings();
  std::mt19937 rng(sc.seed);
  std::normal_distribution<double> unit(0.0, 1.0);
  const double sd_i = sc.current_noise_a > 0 ? sc.current_noise_a : s0.current_noise_a;
  Trace tr;
  const auto steps = static_cast<int>(kFlightS / kDt);
  for (int k = 0; k < steps; ++k) {
    const double t = k * kDt;
    const double i_true = truth.step(flight_current_a(t, rng), BatteryString::kOpen, kDt);
    if (sc.truth_process_noise) {
      for (std::size_t j = 0; j < truth.size(); ++j) {
        const auto& s = est[j].settings();
        const BatteryParams& bp = p[j];
        BatteryState x = truth.state(j);
        x.q_b_c() += unit(rng) * s.soc_random_walk_per_sqrt_s * bp.C_max_c * std::sqrt(kDt);
        x.q_cp_c() += unit(rng) * s.rc_voltage_random_walk_v_per_sqrt_s * bp.C_cp0_f * std::sqrt(kDt);
        x.q_cs_c() += unit(rng) * s.rc_voltage_random_walk_v_per_sqrt_s * bp.C_s_f * std::sqrt(kDt);
        truth.set_state(j, x);
      }
    }
    const double i_meas = i_true + sd_i * unit(rng);
    const double t_next = t + kDt;
    tr.time_s.push_back(t_next);
    tr.current_a.push_back(i_true);
    for (std::size_t j = 0; j < truth.size(); ++j) {
      double v = truth.pack_voltage_v(j) + est[j].settings().voltage_noise_v * unit(rng);
      if (j == 0 && sc.fault) v = sc.fault(t_next, v);
      const PackEstimate e = est[j].step({t_next, i_meas, v});
      const Eigen::Vector3d err = e.mean - truth.state(j);
      tr.soc_error[j].push_back(e.soc - truth.pack_soc(j));
      tr.soc_std[j].push_back(e.soc_std);
      tr.nees[j].push_back(err.dot(e.covariance.ldlt().solve(err)));
      tr.nis[j].push_back(e.nis);
      tr.innovation_v[j].push_back(e.innovation_v);
      tr.counters[j] = e.counters;
    }
  }
  return tr;
}

double max_abs_after(const std::vector<double>& t, const std::vector<double>& v, double from_s) {
  double m = 0;
  for (std::size_t k = 0; k < t.size(); ++k)
    if (t[k] >= from_s) m = std::max(m, std::abs(v[k]));
  return m;
}

// First time after which |error| stays under the bound to the end.
double settle_time_s(const std::vector<double>& t, const std::vector<double>& err, double bound) {
  double settled = t.front();
  for (std::size_t k = 0; k < t.size(); ++k)
    if (std::abs(err[k]) >= bound) settled = t[k];
  return settled;
}

TEST(PackEstimator, ConvergesFrom20PercentOffWithin120s) {
  for (double offset : {-0.20, +0.20}) {
    Scenario sc;
    sc.true_soc0 = offset < 0 ? 0.95 : 0.7;
    sc.filter_soc0 = sc.true_soc0 + offset;
    const Trace tr = run(sc);
    for (int j = 0; j < 2; ++j) {
      const double settle = settle_time_s(tr.time_s, tr.soc_error[j], 0.02);
      std::printf("start %+.0f %% SOC, pack %d: within 2 %% SOC from %.1f s on; max |error| after 120 s %.4f\n",
                  offset * 100, j + 1, settle, max_abs_after(tr.time_s, tr.soc_error[j], 120.0));
      EXPECT_LE(settle, 120.0) << "pack " << j + 1 << ", offset " << offset;
      EXPECT_LT(max_abs_after(tr.time_s, tr.soc_error[j], 120.0), 0.02);
    }
    EXPECT_EQ(tr.counters[0].covariance_resets, 0u);
  }
}

// Consistency, Monte Carlo (Bar-Shalom, Li, Kirubarajan 2001, Sec. 5.4): K
// runs whose truth carries exactly the noise the filter assumes. At each step
// the NEES averaged over K runs, times K, is chi-square with 3K dof; the NIS
// average times K is chi-square with K dof. A consistent filter keeps the
// averages inside the two-sided 95 % bounds at about 95 % of the steps.
TEST(PackEstimator, NeesAndNisInsideTheirChiSquareBounds) {
  constexpr int kRuns = 20;
  std::vector<Trace> traces;
  for (int r = 0; r < kRuns; ++r) {
    Scenario sc;
    sc.true_soc0 = 0.9;
    sc.filter_soc0 = 0.85;
    sc.seed = 100u + static_cast<unsigned>(r);
    sc.truth_process_noise = true;
    traces.push_back(run(sc));
  }
  const boost::math::chi_squared nees_dist(3.0 * kRuns), nis_dist(1.0 * kRuns);
  const double nees_lo = boost::math::quantile(nees_dist, 0.025) / kRuns;
  const double nees_hi = boost::math::quantile(nees_dist, 0.975) / kRuns;
  const double nis_lo = boost::math::quantile(nis_dist, 0.025) / kRuns;
  const double nis_hi = boost::math::quantile(nis_dist, 0.975) / kRuns;
  const std::vector<double>& t = traces[0].time_s;
  for (int j = 0; j < 2; ++j) {
    int counted = 0, nees_in = 0, nis_in = 0, nees_above = 0, nis_above = 0;
    double nees_sum = 0, nis_sum = 0;
    for (std::size_t k = 0; k < t.size(); ++k) {
      if (t[k] < 120.0) continue;  // past the initial transient
      double nees = 0, nis = 0;
      for (const auto& tr : traces) {
        nees += tr.nees[j][k] / kRuns;
        nis += (std::isfinite(tr.nis[j][k]) ? tr.nis[j][k] : 1.0) / kRuns;
      }
      ++counted;
      nees_sum += nees;
      nis_sum += nis;
      nees_in += nees >= nees_lo && nees <= nees_hi;
      nis_in += nis >= nis_lo && nis <= nis_hi;
      nees_above += nees > nees_hi;
      nis_above += nis > nis_hi;
    }
    const double nees_frac = static_cast<double>(nees_in) / counted;
    const double nis_frac = static_cast<double>(nis_in) / counted;
    std::printf("pack %d: mean NEES %.2f (3 expected), inside [%.2f, %.2f] at %.1f %% of steps (%.1f %% above); "
                "mean NIS %.2f (1 expected), inside [%.2f, %.2f] at %.1f %% (%.1f %% above)\n",
                j + 1, nees_sum / counted, nees_lo, nees_hi, 100 * nees_frac, 100.0 * nees_above / counted,
                nis_sum / counted, nis_lo, nis_hi, 100 * nis_frac, 100.0 * nis_above / counted);
    EXPECT_GE(nees_frac, 0.80) << "pack " << j + 1;
    EXPECT_GE(nis_frac, 0.85) << "pack " << j + 1;
  }
}

struct FaultCase {
  const char* name;
  std::function<double(double, double)> fault;
  double from_s, to_s;
  bool frozen = false;
};

// Each fault hits pack 0's voltage from 300 s on; the estimate must stay
// bounded, skip what it should, and be back within 2 % SOC 120 s after the
// fault ends. Bound while faulty: 2 % (the convergence bound) plus, for a
// frozen reading, the charge drawn while it was frozen as a fraction of C_max:
// a reading that does not move can hide at most that much discharge, since
// the current still drives the prediction.
TEST(PackEstimator, SurvivesSensorFaults) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  double stuck_v = nan;
  const std::vector<FaultCase> cases = {
      {"dropout (NaN for 30 s)", [nan](double t, double v) { return t >= 300 && t < 330 ? nan : v; }, 300, 330},
      {"single NaN", [nan](double t, double v) { return std::abs(t - 300.0) < 0.05 ? nan : v; }, 300, 300.1},
      // Long enough to span the 19 -> 29 A step at 325 s: the frozen reading
      // then disagrees with the load by more than the gate allows.
      {"stuck sensor for 120 s",
       [&stuck_v](double t, double v) {
         if (t < 300 || t >= 420) return v;
         if (std::isnan(stuck_v)) stuck_v = v;
         return stuck_v;
       },
       300, 420, true},
      {"1 V spike", [](double t, double v) { return std::abs(t - 300.0) < 0.05 ? v + 1.0 : v; }, 300, 300.1},
  };
  Scenario clean;
  const Trace base = run(clean);
  for (const auto& fc : cases) {
    Scenario sc;
    sc.fault = fc.fault;
    const Trace tr = run(sc);
    const double max_err = max_abs_after(tr.time_s, tr.soc_error[0], 120.0);
    double drawn_c = 0;
    for (std::size_t k = 0; k < tr.time_s.size(); ++k)
      if (tr.time_s[k] > fc.from_s && tr.time_s[k] <= fc.to_s) drawn_c += tr.current_a[k] * kDt;
    const double bound = 0.02 + (fc.frozen ? drawn_c / packs()[0].C_max_c : 0.0);
    const double after = max_abs_after(tr.time_s, tr.soc_error[0], fc.to_s + 120.0);
    const auto skipped = tr.counters[0].skipped();
    std::printf("%s: max |SOC error| after 120 s %.4f (bound %.4f), after recovery %.4f; skipped %llu (clean run %llu)\n",
                fc.name, max_err, bound, after, static_cast<unsigned long long>(skipped),
                static_cast<unsigned long long>(base.counters[0].skipped()));
    EXPECT_LT(max_err, bound) << fc.name;
    EXPECT_LT(after, 0.02) << fc.name;
    EXPECT_GT(skipped, base.counters[0].skipped()) << fc.name;
    EXPECT_EQ(tr.counters[0].covariance_resets, 0u) << fc.name;
  }
}

TEST(PackEstimator, DropoutIsCountedAsNaNSkipsAndWidensTheUncertainty) {
  Scenario sc;
  const double nan = std::numeric_limits<double>::quiet_NaN();
  sc.fault = [nan](double t, double v) { return t >= 300 && t < 330 ? nan : v; };
  const Trace tr = run(sc);
  EXPECT_EQ(tr.counters[0].skipped_nan, 300u);  // 30 s at 10 Hz
  const auto at = [&](double t_s) { return static_cast<std::size_t>(std::lround(t_s / kDt)) - 1; };
  EXPECT_GT(tr.soc_std[0][at(329.9)], tr.soc_std[0][at(299.9)]);
}

TEST(PackEstimator, OutputCarriesSigmaPointsThatReproduceTheMean) {
  const BatteryParams bp = edge();
  PackEstimator est(bp, 0.8, default_pack_settings(bp));
  PackEstimate e = est.step({0.0, 0.0, 19.9});
  e = est.step({0.1, 20.0, 19.7});
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < e.sigma_points.size(); ++i) mean += e.weights_mean[i] * e.sigma_points[i];
  for (std::size_t i = 0; i < e.sigma_points.size(); ++i) {
    const Eigen::Vector3d d = e.sigma_points[i] - e.mean;
    cov += e.weights_cov[i] * d * d.transpose();
  }
  EXPECT_LT((mean - e.mean).norm(), 1e-9 * e.mean.norm());
  EXPECT_LT((cov - e.covariance).norm(), 1e-9 * e.covariance.norm());
  EXPECT_NEAR(e.innovation_v, e.voltage_v - e.voltage_est_v, 1e-12);
  EXPECT_NEAR(e.soc_std, std::sqrt(e.covariance(0, 0)) / bp.C_max_c, 1e-15);
}

TEST(PackEstimator, NaNCurrentAndTimeGoingBackAreFlaggedNotFatal) {
  const BatteryParams bp = edge();
  PackEstimator est(bp, 0.8, default_pack_settings(bp));
  est.step({0.0, 20.0, 19.5});
  PackEstimate e = est.step({0.1, std::numeric_limits<double>::quiet_NaN(), 19.5});
  EXPECT_TRUE(e.status & pack_status::kCurrentInvalid);
  EXPECT_DOUBLE_EQ(e.current_a, 20.0);
  e = est.step({0.05, 20.0, 19.5});
  EXPECT_TRUE(e.status & pack_status::kTimeNotIncreasing);
  EXPECT_FALSE(e.fused);
  EXPECT_TRUE(std::isfinite(e.soc));
}

TEST(PackEstimator, ARepeatedTimeFusesTheLaterReadingWithoutAPrediction) {
  // A recorded file's step change at the same time: the second row at 0.1 s is
  // a zero step (no prediction, no division by it) and its voltage is still fused.
  const BatteryParams bp = edge();
  PackEstimator est(bp, 0.8, default_pack_settings(bp));
  est.step({0.0, 20.0, 19.5});
  const PackEstimate first = est.step({0.1, 20.0, 19.5});
  // A reading 20 mV off the model's (well inside the gate, which 1 V off would not be).
  const PackEstimate again = est.step({0.1, 5.0, first.voltage_est_v + 0.02});
  EXPECT_FALSE(again.status & pack_status::kTimeNotIncreasing);
  EXPECT_TRUE(again.fused);
  EXPECT_DOUBLE_EQ(again.time_s, 0.1);
  EXPECT_TRUE(std::isfinite(again.soc));
  EXPECT_NE(again.soc, first.soc);               // the later reading moved the estimate
  EXPECT_LE(again.soc_std, first.soc_std);       // an update without a prediction only narrows
}

}  // namespace
}  // namespace hilstand
