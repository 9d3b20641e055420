// The generic UKF: exactness on a linear system, skipping NaN and gated
// measurements, Cholesky repair, and no heap allocation in a step.

#include "estimation/ukf.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <limits>
#include <new>

#include "estimation/pack_estimator.h"
#include "model/battery_file.h"

// Counting allocator for the whole test binary: the only way to see every heap
// allocation a step makes. Counting is off unless a test switches it on.
namespace {
std::atomic<bool> g_counting{false};
std::atomic<long> g_allocations{0};
}  // namespace

// GCC sees free() on memory from operator new; here both sides are ours (malloc).
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t n) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n == 0 ? 1 : n)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void* operator new(std::size_t n, std::align_val_t a) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  const auto align = static_cast<std::size_t>(a);
  if (void* p = std::aligned_alloc(align, (n + align - 1) / align * align)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n, std::align_val_t a) { return operator new(n, a); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
void operator delete(void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { std::free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { std::free(p); }
#pragma GCC diagnostic pop

namespace hilstand {
namespace {

using Ukf2 = UnscentedKalmanFilter<2, 1>;

// Constant-velocity model: position and velocity, position measured.
const auto kLinearF = [](const Ukf2::State& x) { return Ukf2::State(x(0) + 0.1 * x(1), x(1)); };
const auto kLinearH = [](const Ukf2::State& x) { return Ukf2::Measurement(x(0)); };

TEST(Ukf, WeightsFollowTheScaledUnscentedTransform) {
  Ukf2 f(Ukf2::State::Zero(), Ukf2::StateCov::Identity());  // defaults alpha 1, beta 2, kappa 0
  EXPECT_DOUBLE_EQ(f.mean_weights()(0), 0.0);
  EXPECT_DOUBLE_EQ(f.covariance_weights()(0), 2.0);
  EXPECT_DOUBLE_EQ(f.mean_weights().sum(), 1.0);
  EXPECT_DOUBLE_EQ(f.sigma_spread(), std::sqrt(2.0));
  UkfSettings nasa;  // NASA's alpha 1, beta 0, kappa 3 - n: for n = 6 the centre weight is -1
  nasa.ut = {1.0, 0.0, -3.0};
  UnscentedKalmanFilter<6, 1> g(UnscentedKalmanFilter<6, 1>::State::Zero(),
                                UnscentedKalmanFilter<6, 1>::StateCov::Identity(), nasa);
  EXPECT_DOUBLE_EQ(g.mean_weights()(0), -1.0);
  EXPECT_NEAR(g.mean_weights().sum(), 1.0, 1e-12);
}

TEST(Ukf, MatchesTheKalmanFilterOnALinearSystem) {
  // On a linear model the unscented transform is exact, so the UKF must equal
  // the Kalman filter computed by hand.
  Eigen::Matrix2d P = Eigen::Matrix2d::Identity() * 4.0;
  Eigen::Vector2d x(1.0, -0.5);
  Ukf2 ukf(x, P);
  const Eigen::Matrix2d A = (Eigen::Matrix2d() << 1.0, 0.1, 0.0, 1.0).finished();
  const Eigen::RowVector2d H(1.0, 0.0);
  const Eigen::Matrix2d Q = Eigen::Matrix2d::Identity() * 0.01;
  const double R = 0.25;
  const double ys[] = {1.2, 0.9, 0.7, 0.8, 0.4};
  for (double y : ys) {
    ukf.predict(kLinearF, Q);
    ukf.update(kLinearH, Ukf2::Measurement(y), Ukf2::MeasurementCov(R));
    x = A * x;
    P = A * P * A.transpose() + Q;
    const double S = H * P * H.transpose() + R;
    const Eigen::Vector2d K = P * H.transpose() / S;
    x += K * (y - H * x);
    P -= K * S * K.transpose();
  }
  EXPECT_LT((ukf.x() - x).norm(), 1e-12);
  EXPECT_LT((ukf.P() - P).norm(), 1e-12);
  EXPECT_EQ(ukf.counters().fused, 5u);
}

TEST(Ukf, ProposalLeavesTheEstimateUntilAccepted) {
  Ukf2 ukf(Ukf2::State(0.0, 0.0), Ukf2::StateCov::Identity());
  const auto p = ukf.propose_update(kLinearH, Ukf2::Measurement(1.0), Ukf2::MeasurementCov(1.0));
  EXPECT_DOUBLE_EQ(p.innovation(0), 1.0);
  EXPECT_DOUBLE_EQ(p.S(0, 0), 2.0);
  EXPECT_DOUBLE_EQ(p.nis, 0.5);
  EXPECT_EQ(ukf.x(), Ukf2::State(0.0, 0.0));
  EXPECT_EQ(ukf.reject(p), ukf_status::kSkippedByCaller);
  EXPECT_EQ(ukf.x(), Ukf2::State(0.0, 0.0));
  EXPECT_EQ(ukf.accept(p), ukf_status::kOk);
  EXPECT_DOUBLE_EQ(ukf.x()(0), 0.5);
  EXPECT_EQ(ukf.counters().skipped_by_caller, 1u);
}

TEST(Ukf, NaNMeasurementIsSkippedAndCounted) {
  Ukf2 ukf(Ukf2::State(0.0, 0.0), Ukf2::StateCov::Identity());
  const auto s = ukf.update(kLinearH, Ukf2::Measurement(std::numeric_limits<double>::quiet_NaN()),
                            Ukf2::MeasurementCov(1.0));
  EXPECT_TRUE(s & ukf_status::kSkippedNaN);
  EXPECT_EQ(ukf.counters().skipped_nan, 1u);
  EXPECT_TRUE(ukf.x().allFinite());
  EXPECT_EQ(ukf.P(), Ukf2::StateCov::Identity());
}

TEST(Ukf, MeasurementOutsideTheChiSquareGateIsSkipped) {
  Ukf2 ukf(Ukf2::State(0.0, 0.0), Ukf2::StateCov::Identity());
  // S = 2, gate 10.828 (99.9 %, 1 dof): |innovation| > 4.65 is gated.
  auto p = ukf.propose_update(kLinearH, Ukf2::Measurement(4.6), Ukf2::MeasurementCov(1.0));
  EXPECT_EQ(p.verdict, UpdateVerdict::kFuse);
  p = ukf.propose_update(kLinearH, Ukf2::Measurement(4.7), Ukf2::MeasurementCov(1.0));
  EXPECT_EQ(p.verdict, UpdateVerdict::kSkipGate);
  EXPECT_TRUE(ukf.accept(p) & ukf_status::kSkippedGate);
  EXPECT_EQ(ukf.x(), Ukf2::State(0.0, 0.0));
  EXPECT_EQ(ukf.counters().skipped_gate, 1u);
}

TEST(Ukf, PersistentGatingInflatesTheCovarianceToReacquire) {
  UkfSettings s;
  s.gate_lockout_samples = 5;
  Ukf2 ukf(Ukf2::State(0.0, 0.0), Ukf2::StateCov::Identity() * 0.01, s);
  std::uint32_t flags = 0;
  int k = 0;
  for (; k < 100 && ukf.x()(0) < 5.0; ++k) flags |= ukf.update(kLinearH, Ukf2::Measurement(10.0), Ukf2::MeasurementCov(0.01));
  EXPECT_TRUE(flags & ukf_status::kCovarianceInflated);
  EXPECT_GE(ukf.counters().inflations, 1u);
  EXPECT_GT(ukf.x()(0), 5.0) << "the filter never re-acquired the measured state";
}

TEST(Ukf, BrokenCovarianceIsRepairedNotFatal) {
  // Not positive definite (eigenvalues 3 and -1): LLT fails, jitter cannot fix
  // it, so the covariance is reset to its diagonal and flagged.
  Ukf2::StateCov P;
  P << 1.0, 2.0, 2.0, 1.0;
  Ukf2 ukf(Ukf2::State(0.0, 0.0), P);
  const std::uint32_t s = ukf.predict(kLinearF, Ukf2::StateCov::Identity() * 1e-4);
  EXPECT_TRUE(s & ukf_status::kCholeskyRepaired);
  EXPECT_TRUE(s & ukf_status::kCovarianceReset);
  EXPECT_EQ(ukf.counters().covariance_resets, 1u);
  EXPECT_TRUE(ukf.P().allFinite());
  EXPECT_EQ(Eigen::LLT<Ukf2::StateCov>(ukf.P()).info(), Eigen::Success);

  // Semi-definite (a round-off casualty): jitter repairs it without a reset.
  Ukf2::StateCov Ps;
  Ps << 1.0, 1.0, 1.0, 1.0;
  Ukf2 semi(Ukf2::State(0.0, 0.0), Ps);
  const std::uint32_t s2 = semi.update(kLinearH, Ukf2::Measurement(0.1), Ukf2::MeasurementCov(1.0));
  EXPECT_TRUE(s2 & ukf_status::kCholeskyRepaired);
  EXPECT_FALSE(s2 & ukf_status::kCovarianceReset);
  EXPECT_EQ(semi.counters().fused, 1u);

  // NaN in P: reset to the initial diagonal, the run goes on.
  Ukf2 nan_p(Ukf2::State(0.0, 0.0), Ukf2::StateCov::Identity());
  nan_p.reset(Ukf2::State(0.0, 0.0), Ukf2::StateCov::Constant(std::numeric_limits<double>::quiet_NaN()));
  EXPECT_TRUE(nan_p.predict(kLinearF, Ukf2::StateCov::Identity() * 1e-4) & ukf_status::kCovarianceReset);
  EXPECT_TRUE(nan_p.P().allFinite());
  EXPECT_TRUE(nan_p.x().allFinite());
}

TEST(Ukf, NonFinitePredictionKeepsThePrior) {
  Ukf2 ukf(Ukf2::State(1.0, 1.0), Ukf2::StateCov::Identity());
  const auto bad = [](const Ukf2::State& x) { return Ukf2::State(std::log(x(0) - 10.0), x(1)); };
  EXPECT_TRUE(ukf.predict(bad, Ukf2::StateCov::Identity()) & ukf_status::kPredictionRejected);
  EXPECT_EQ(ukf.x(), Ukf2::State(1.0, 1.0));
  EXPECT_EQ(ukf.counters().rejected_predictions, 1u);
}

TEST(Ukf, AStepAllocatesNothing) {
  Ukf2 ukf(Ukf2::State(0.0, 1.0), Ukf2::StateCov::Identity());
  const BatteryParams params =
      load_battery_file(std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/edge540-pack.toml").params;
  PackEstimator pack(params, 0.8, default_pack_settings(params));
  pack.step({0.0, 20.0, 19.8});
  g_allocations = 0;
  g_counting = true;
  for (int k = 0; k < 100; ++k) {
    ukf.predict(kLinearF, Ukf2::StateCov::Identity() * 1e-3);
    const auto p = ukf.propose_update(kLinearH, Ukf2::Measurement(0.1 * k), Ukf2::MeasurementCov(0.1));
    ukf.accept(p);
    const PackEstimate e = pack.step({0.1 * (k + 1), 20.0, 19.8 - 0.001 * k});
    if (!std::isfinite(e.soc)) break;
  }
  g_counting = false;
  EXPECT_EQ(g_allocations.load(), 0);
  // The counter works: a vector allocates.
  g_counting = true;
  { std::vector<double> v(10); (void)v; }
  g_counting = false;
  EXPECT_GE(g_allocations.load(), 1);
}

}  // namespace
}  // namespace hilstand
