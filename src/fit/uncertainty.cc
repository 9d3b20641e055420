#include "fit/uncertainty.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>

namespace hilstand::fit::detail {

HacCovariance hac_covariance(const std::vector<Eigen::MatrixXd>& jacobians,
                             const std::vector<Eigen::VectorXd>& residuals,
                             const std::vector<std::vector<bool>>& counted) {
  HacCovariance out;
  if (jacobians.empty()) return out;
  const Eigen::Index m = jacobians.front().cols();
  out.cov = Eigen::MatrixXd::Constant(m, m, std::numeric_limits<double>::quiet_NaN());
  if (m == 0) return out;

  // The lag-1 autocorrelation of the fitted rows' residuals (pairs of
  // consecutive fitted rows within a set).
  double c0 = 0, c1 = 0;
  std::size_t n = 0;
  for (std::size_t d = 0; d < residuals.size(); ++d) {
    const auto& r = residuals[d];
    for (Eigen::Index k = 0; k < r.size(); ++k) {
      if (!counted[d][std::size_t(k)]) continue;
      c0 += r(k) * r(k);
      ++n;
      if (k > 0 && counted[d][std::size_t(k - 1)]) c1 += r(k) * r(k - 1);
    }
  }
  if (n <= std::size_t(m) || !(c0 > 0)) return out;
  out.rho = c1 / c0;
  // Andrews (1991), Parzen kernel, AR(1) plug-in: L = 2.6614 (alpha n)^(1/5),
  // alpha = 4 rho^2 / (1 - rho)^4. rho is capped at 0.99 (a random walk has no
  // finite window) and the window at a quarter of the rows. Parzen's bias
  // falls as 1/L^2, Bartlett's only as 1/L: under strong correlation the
  // Bartlett window undercovers (README.md, "Uncertainty").
  const double rho = std::clamp(out.rho, -0.99, 0.99);
  const double alpha = 4 * rho * rho / std::pow(1 - rho, 4);
  const double lag = std::ceil(2.6614 * std::pow(alpha * double(n), 0.2));
  out.lag = static_cast<int>(std::clamp(lag, 0.0, double(n) / 4));

  // Bread: (J^T J)^+, the pseudo-inverse over the directions the data see.
  Eigen::MatrixXd JtJ = Eigen::MatrixXd::Zero(m, m);
  for (const auto& J : jacobians) JtJ.noalias() += J.transpose() * J;
  const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(JtJ);
  const double lambda_max = eig.eigenvalues().cwiseAbs().maxCoeff();
  Eigen::VectorXd inv = Eigen::VectorXd::Zero(m);
  for (Eigen::Index i = 0; i < m; ++i) {
    if (eig.eigenvalues()(i) > 1e-12 * lambda_max) inv(i) = 1 / eig.eigenvalues()(i);
  }
  const Eigen::MatrixXd bread = eig.eigenvectors() * inv.asDiagonal() * eig.eigenvectors().transpose();

  // Meat: sum over lags l < L of w(l / L) (G_l + G_l^T), G_l = sum_k g_k
  // g_{k-l}^T, g_k = J_k^T r_k the score of row k, w the Parzen kernel.
  auto parzen = [](double x) { return x <= 0.5 ? 1 - 6 * x * x + 6 * x * x * x : 2 * (1 - x) * (1 - x) * (1 - x); };
  Eigen::MatrixXd meat = Eigen::MatrixXd::Zero(m, m);
  for (std::size_t d = 0; d < jacobians.size(); ++d) {
    const auto& J = jacobians[d];
    const auto& r = residuals[d];
    Eigen::MatrixXd g(J.rows(), m);  // row k: the score of row k (zero when not fitted)
    for (Eigen::Index k = 0; k < J.rows(); ++k) {
      if (counted[d][std::size_t(k)]) {
        g.row(k) = J.row(k) * r(k);
      } else {
        g.row(k).setZero();
      }
    }
    meat.noalias() += g.transpose() * g;
    for (int l = 1; l < out.lag && l < J.rows(); ++l) {
      const double w = parzen(double(l) / double(out.lag));
      const Eigen::Index len = J.rows() - l;
      const Eigen::MatrixXd G = g.bottomRows(len).transpose() * g.topRows(len);
      meat.noalias() += w * (G + G.transpose());
    }
  }
  out.cov = double(n) / double(n - std::size_t(m)) * bread * meat * bread;
  return out;
}

}  // namespace hilstand::fit::detail
