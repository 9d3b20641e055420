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
  // Andrews (1991), Bartlett kernel, AR(1) plug-in: L = 1.1447 (alpha n)^(1/3),
  // alpha = 4 rho^2 / ((1 - rho)^2 (1 + rho)^2). rho is capped at 0.99 (a
  // random walk has no finite window) and the window at a quarter of the rows.
  const double rho = std::clamp(out.rho, -0.99, 0.99);
  const double alpha = 4 * rho * rho / ((1 - rho) * (1 - rho) * (1 + rho) * (1 + rho));
  const double lag = std::ceil(1.1447 * std::cbrt(alpha * double(n)));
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

  // Meat: sum over lags l <= L of w_l (G_l + G_l^T), G_l = sum_k g_k g_{k-l}^T,
  // g_k = J_k^T r_k the score of row k, w_l = 1 - l / (L + 1).
  Eigen::MatrixXd meat = Eigen::MatrixXd::Zero(m, m);
  for (std::size_t d = 0; d < jacobians.size(); ++d) {
    const auto& J = jacobians[d];
    const auto& r = residuals[d];
    Eigen::MatrixXd g(J.rows(), m);  // row k: the score of row k (zero when not fitted)
    for (Eigen::Index k = 0; k < J.rows(); ++k) {
      g.row(k) = counted[d][std::size_t(k)] ? Eigen::RowVectorXd(J.row(k) * r(k)) : Eigen::RowVectorXd::Zero(m);
    }
    meat.noalias() += g.transpose() * g;
    for (int l = 1; l <= out.lag && l < J.rows(); ++l) {
      const double w = 1.0 - double(l) / double(out.lag + 1);
      const Eigen::Index len = J.rows() - l;
      const Eigen::MatrixXd G = g.bottomRows(len).transpose() * g.topRows(len);
      meat.noalias() += w * (G + G.transpose());
    }
  }
  out.cov = double(n) / double(n - std::size_t(m)) * bread * meat * bread;
  return out;
}

}  // namespace hilstand::fit::detail
