#pragma once
// A generic unscented Kalman filter over fixed-size Eigen types (state dim N,
// measurement dim M), additive process and measurement noise. Every matrix is
// fixed-size, so a step never touches the heap (tests/estimation/ukf_test.cc
// counts allocations to prove it).
//
// References, cited by equation below:
//   [JU97]  S. Julier, J. Uhlmann, "A New Extension of the Kalman Filter to
//           Nonlinear Systems", Proc. AeroSense 1997.
//   [WM00]  E. Wan, R. van der Merwe, "The Unscented Kalman Filter for Nonlinear
//           Estimation", Proc. IEEE AS-SPCC 2000 (Eqs. 15 and Algorithm 3.1,
//           eqs. 17-20 for the additive-noise form used here).
//   [vdM04] R. van der Merwe, "Sigma-Point Kalman Filters for Probabilistic
//           Inference in Dynamic State-Space Models", PhD thesis, OGI 2004
//           (Algorithm 8, eqs. 3.170-3.186: additive noise, sigma points redrawn
//           after the time update).
//
// The step is split: predict(f, Q), then propose_update(h, y, R) returns the
// innovation, its covariance and NIS without changing the estimate; accept()
// fuses it (or counts the skip the proposal's verdict calls for), reject()
// drops it on the caller's say-so. Nothing here asserts or throws on bad
// numbers: a NaN measurement or one outside the NIS gate is skipped and
// counted, a covariance that fails Cholesky is repaired and flagged.

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>

namespace hilstand {

// Scaled unscented transform parameters [WM00 Eq. 15]:
//   lambda = alpha^2 (n + kappa) - n,  sigma spread sqrt(n + lambda),
//   W0m = lambda / (n + lambda),  W0c = W0m + 1 - alpha^2 + beta,
//   Wi  = 1 / (2 (n + lambda)), i = 1..2n.
// Defaults alpha = 1, beta = 2, kappa = 0: lambda = 0, so W0m = 0, W0c = 2 and
// every covariance weight is >= 0; a sum of outer products with non-negative
// weights plus Q is positive definite by construction. beta = 2 is optimal for
// a Gaussian prior [WM00]; alpha = 1 keeps the points at sqrt(n) sigma, which
// on a 3-state battery samples the OCV curve over a span the data can check.
// A small alpha (1e-3, common in textbooks) gives W0 ~ -1e6 and amplifies
// round-off. NASA's reference (GSAP / progpy UKF) uses alpha = 1, beta = 0,
// kappa = 3 - n: for n > 3 this makes W0 = (3 - n) / 3 negative, and the
// predicted covariance (a weighted sum with a negative term) can lose positive
// definiteness; then its Cholesky fails.
struct UnscentedTransformParams {
  double alpha = 1.0;
  double beta = 2.0;
  double kappa = 0.0;
};

// Chi-square quantiles at 99.9 % for 1..6 degrees of freedom: the default NIS
// gate. A consistent filter rejects one good measurement in a thousand.
constexpr double chi_square_999(int dof) {
  constexpr std::array<double, 6> q = {10.828, 13.816, 16.266, 18.467, 20.515, 22.458};
  return dof >= 1 && dof <= 6 ? q[static_cast<std::size_t>(dof - 1)] : 3.0 * dof + 10.0;
}

// Status flags of one filter call (bitwise or). None of them ends a run.
namespace ukf_status {
inline constexpr std::uint32_t kOk = 0;
inline constexpr std::uint32_t kCholeskyRepaired = 1u << 0;   // jitter added to P, then LLT worked
inline constexpr std::uint32_t kCovarianceReset = 1u << 1;    // repair failed: P reset to its diagonal
inline constexpr std::uint32_t kSkippedNaN = 1u << 2;         // measurement not finite, not fused
inline constexpr std::uint32_t kSkippedGate = 1u << 3;        // NIS above the gate, not fused
inline constexpr std::uint32_t kSkippedByCaller = 1u << 4;    // reject() called
inline constexpr std::uint32_t kBadInnovationCov = 1u << 5;   // S not positive definite: not fused
inline constexpr std::uint32_t kPredictionRejected = 1u << 6; // f gave non-finite values: prior kept
inline constexpr std::uint32_t kCovarianceInflated = 1u << 7; // gate lock-out broken by inflating P
}  // namespace ukf_status

struct UkfCounters {
  std::uint64_t predictions = 0;
  std::uint64_t fused = 0;
  std::uint64_t skipped_nan = 0;
  std::uint64_t skipped_gate = 0;
  std::uint64_t skipped_by_caller = 0;
  std::uint64_t bad_innovation_cov = 0;
  std::uint64_t cholesky_repairs = 0;
  std::uint64_t covariance_resets = 0;
  std::uint64_t rejected_predictions = 0;
  std::uint64_t inflations = 0;
  std::uint64_t consecutive_gated = 0;  // current run of gate rejections

  std::uint64_t skipped() const { return skipped_nan + skipped_gate + skipped_by_caller + bad_innovation_cov; }
};

struct UkfSettings {
  UnscentedTransformParams ut;
  double nis_gate = 0;  // 0: chi_square_999(M)
  // Relative jitter for the Cholesky repair: P + eps * (trace(P)/n) * I, eps
  // growing x100 per retry, three retries.
  double jitter_rel = 1e-9;
  // After this many gate rejections in a row, P is multiplied by
  // lockout_inflation so the filter can re-acquire a state it has lost, rather
  // than rejecting every measurement for the rest of a run. 0 disables it.
  std::uint64_t gate_lockout_samples = 50;
  double lockout_inflation = 10.0;
};

enum class UpdateVerdict { kFuse, kSkipNaN, kSkipGate, kSkipBadInnovationCov };

template <int N, int M>
class UnscentedKalmanFilter {
 public:
  static constexpr int kStateDim = N;
  static constexpr int kMeasurementDim = M;
  static constexpr int kSigmaPoints = 2 * N + 1;
  using State = Eigen::Matrix<double, N, 1>;
  using StateCov = Eigen::Matrix<double, N, N>;
  using Measurement = Eigen::Matrix<double, M, 1>;
  using MeasurementCov = Eigen::Matrix<double, M, M>;
  using Gain = Eigen::Matrix<double, N, M>;
  using SigmaPoints = Eigen::Matrix<double, N, kSigmaPoints>;
  using Weights = Eigen::Matrix<double, kSigmaPoints, 1>;

  // What an update would do, computed from the predicted state; the estimate
  // is unchanged until accept().
  struct Proposal {
    Measurement y = Measurement::Zero();           // the measurement
    Measurement y_pred = Measurement::Zero();      // predicted measurement, sum Wm Y_i [vdM04 3.182]
    Measurement innovation = Measurement::Zero();  // y - y_pred
    MeasurementCov S = MeasurementCov::Zero();     // innovation covariance [vdM04 3.183]
    Gain K = Gain::Zero();                         // Kalman gain P_xy S^-1 [vdM04 3.185]
    double nis = 0;                                // innovation' S^-1 innovation
    UpdateVerdict verdict = UpdateVerdict::kFuse;
    std::uint32_t status = ukf_status::kOk;        // repairs done while proposing
  };

  UnscentedKalmanFilter(const State& x0, const StateCov& P0, const UkfSettings& settings = {})
      : x_(x0), P_(P0), P0_diag_(P0.diagonal().cwiseAbs()), settings_(settings) {
    if (settings_.nis_gate <= 0) settings_.nis_gate = chi_square_999(M);
    const double n = N;
    const auto& ut = settings_.ut;
    const double lambda = ut.alpha * ut.alpha * (n + ut.kappa) - n;  // [WM00 Eq. 15]
    gamma_ = std::sqrt(n + lambda);
    Wm_.setConstant(1.0 / (2.0 * (n + lambda)));
    Wc_ = Wm_;
    Wm_(0) = lambda / (n + lambda);
    Wc_(0) = lambda / (n + lambda) + (1.0 - ut.alpha * ut.alpha + ut.beta);
  }

  const State& x() const { return x_; }
  const StateCov& P() const { return P_; }
  const UkfCounters& counters() const { return counters_; }
  const UkfSettings& settings() const { return settings_; }
  const Weights& mean_weights() const { return Wm_; }
  const Weights& covariance_weights() const { return Wc_; }
  double sigma_spread() const { return gamma_; }

  // Replaces the estimate (e.g. after an external reset).
  void reset(const State& x, const StateCov& P) {
    x_ = x;
    P_ = P;
  }

  // Sigma points of the current estimate [vdM04 3.170]:
  //   X_0 = x, X_i = x + gamma (sqrt P)_i, X_{i+n} = x - gamma (sqrt P)_i.
  // May repair P (flags returned through `status`).
  SigmaPoints sigma_points(std::uint32_t* status = nullptr) {
    SigmaPoints X;
    const std::uint32_t s = draw(x_, P_, X);
    if (status) *status |= s;
    return X;
  }

  // Time update [vdM04 3.171-3.173, WM00 Alg. 3.1]: X_i <- f(X_i),
  // x = sum Wm_i X_i, P = sum Wc_i (X_i - x)(X_i - x)' + Q. `f` maps a State to
  // a State (bind the input and dt into it). A non-finite result keeps the prior
  // (flagged) rather than poisoning every later step.
  template <typename F>
  std::uint32_t predict(F&& f, const StateCov& Q) {
    ++counters_.predictions;
    SigmaPoints X;
    std::uint32_t status = draw(x_, P_, X);
    for (int i = 0; i < kSigmaPoints; ++i) X.col(i) = f(State(X.col(i)));
    const State x = X * Wm_;
    StateCov P = Q;
    for (int i = 0; i < kSigmaPoints; ++i) {
      const State d = X.col(i) - x;
      P.noalias() += Wc_(i) * d * d.transpose();
    }
    if (!x.allFinite() || !P.allFinite()) {
      ++counters_.rejected_predictions;
      return status | ukf_status::kPredictionRejected;
    }
    x_ = x;
    P_ = 0.5 * (P + P.transpose());
    return status;
  }

  // Measurement update, proposed [vdM04 3.180-3.186]: sigma points redrawn from
  // the predicted (x, P), Y_i = h(X_i), y_pred = sum Wm_i Y_i,
  // S = sum Wc_i (Y_i - y_pred)(Y_i - y_pred)' + R,
  // P_xy = sum Wc_i (X_i - x)(Y_i - y_pred)', K = P_xy S^-1,
  // NIS = (y - y_pred)' S^-1 (y - y_pred), chi-square with M dof when consistent.
  template <typename H>
  Proposal propose_update(H&& h, const Measurement& y, const MeasurementCov& R) {
    Proposal p;
    p.y = y;
    SigmaPoints X;
    p.status = draw(x_, P_, X);
    Eigen::Matrix<double, M, kSigmaPoints> Y;
    for (int i = 0; i < kSigmaPoints; ++i) Y.col(i) = h(State(X.col(i)));
    p.y_pred = Y * Wm_;
    p.S = R;
    Gain P_xy = Gain::Zero();
    for (int i = 0; i < kSigmaPoints; ++i) {
      const Measurement dy = Y.col(i) - p.y_pred;
      p.S.noalias() += Wc_(i) * dy * dy.transpose();
      P_xy.noalias() += Wc_(i) * (X.col(i) - x_) * dy.transpose();
    }
    p.innovation = y - p.y_pred;
    if (!y.allFinite()) {
      p.verdict = UpdateVerdict::kSkipNaN;
      p.nis = std::numeric_limits<double>::quiet_NaN();
      return p;
    }
    const Eigen::LLT<MeasurementCov> S_llt(p.S);
    if (S_llt.info() != Eigen::Success || !p.S.allFinite()) {
      p.verdict = UpdateVerdict::kSkipBadInnovationCov;
      p.nis = std::numeric_limits<double>::quiet_NaN();
      return p;
    }
    p.nis = p.innovation.dot(S_llt.solve(p.innovation));
    // K = P_xy S^-1, i.e. K' = S^-1 P_xy' (S symmetric).
    p.K = S_llt.solve(P_xy.transpose()).transpose();
    p.verdict = p.nis > settings_.nis_gate ? UpdateVerdict::kSkipGate : UpdateVerdict::kFuse;
    return p;
  }

  // Applies a proposal: fuses it when its verdict is kFuse, x += K nu,
  // P -= K S K' [vdM04 3.186]; otherwise counts the skip. Returns status flags.
  std::uint32_t accept(const Proposal& p) {
    std::uint32_t status = p.status;
    switch (p.verdict) {
      case UpdateVerdict::kSkipNaN:
        ++counters_.skipped_nan;
        return status | ukf_status::kSkippedNaN;
      case UpdateVerdict::kSkipBadInnovationCov:
        ++counters_.bad_innovation_cov;
        return status | ukf_status::kBadInnovationCov;
      case UpdateVerdict::kSkipGate:
        ++counters_.skipped_gate;
        ++counters_.consecutive_gated;
        status |= ukf_status::kSkippedGate;
        if (settings_.gate_lockout_samples > 0 && counters_.consecutive_gated >= settings_.gate_lockout_samples) {
          P_ *= settings_.lockout_inflation;
          counters_.consecutive_gated = 0;
          ++counters_.inflations;
          status |= ukf_status::kCovarianceInflated;
        }
        return status;
      case UpdateVerdict::kFuse:
        break;
    }
    x_.noalias() += p.K * p.innovation;
    const StateCov P = P_ - p.K * p.S * p.K.transpose();
    P_ = 0.5 * (P + P.transpose());
    ++counters_.fused;
    counters_.consecutive_gated = 0;
    return status;
  }

  // The caller inspected a proposal and decided not to fuse it.
  std::uint32_t reject(const Proposal& p) {
    ++counters_.skipped_by_caller;
    return p.status | ukf_status::kSkippedByCaller;
  }

  // propose_update + accept, for callers that need no inspection.
  template <typename H>
  std::uint32_t update(H&& h, const Measurement& y, const MeasurementCov& R) {
    return accept(propose_update(h, y, R));
  }

 private:
  // Sigma points of (x, P). Repairs P in place when its Cholesky fails:
  // symmetrize, add growing jitter, retry; last resort, reset P to its own
  // diagonal (absolute values, floored by a millionth of P0's). Never asserts.
  std::uint32_t draw(const State& x, StateCov& P, SigmaPoints& X) {
    std::uint32_t status = ukf_status::kOk;
    Eigen::LLT<StateCov> llt(P);
    if (!factor_ok(llt)) {
      status |= ukf_status::kCholeskyRepaired;
      ++counters_.cholesky_repairs;
      P = 0.5 * (P + P.transpose());
      const double scale = std::max(P.trace() / N, 1e-300);
      double eps = settings_.jitter_rel;
      bool ok = false;
      for (int attempt = 0; attempt < 4 && !ok && std::isfinite(scale); ++attempt, eps *= 100.0) {
        llt.compute(P + (eps * scale) * StateCov::Identity());
        ok = factor_ok(llt);
        if (ok) P += (eps * scale) * StateCov::Identity();
      }
      if (!ok) {
        status |= ukf_status::kCovarianceReset;
        ++counters_.covariance_resets;
        State d = P.diagonal().cwiseAbs();
        for (int i = 0; i < N; ++i) {
          const double floor = std::max(1e-6 * P0_diag_(i), 1e-300);
          if (!std::isfinite(d(i)) || d(i) < floor) d(i) = std::isfinite(d(i)) ? floor : P0_diag_(i);
        }
        P = d.asDiagonal();
        llt.compute(P);
      }
    }
    const StateCov L = llt.matrixL();
    X.col(0) = x;
    for (int i = 0; i < N; ++i) {
      X.col(1 + i) = x + gamma_ * L.col(i);
      X.col(1 + N + i) = x - gamma_ * L.col(i);
    }
    return status;
  }

  static bool factor_ok(const Eigen::LLT<StateCov>& llt) {
    if (llt.info() != Eigen::Success) return false;
    const StateCov L = llt.matrixL();
    return L.allFinite() && (L.diagonal().array() > 0).all();
  }

  State x_;
  StateCov P_;
  State P0_diag_;  // fallback scale for the covariance reset
  UkfSettings settings_;
  double gamma_ = 0;
  Weights Wm_, Wc_;
  UkfCounters counters_;
};

}  // namespace hilstand
