#include "fit/covariance.h"

#include <Eigen/Eigenvalues>
#include <cmath>
#include <limits>

namespace hilstand::fit::detail {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

}  // namespace

BlockCovariance block_covariance(ceres::Problem& problem, const std::vector<const double*>& blocks,
                                 const std::vector<double>& scales, double variance) {
  const std::size_t m = blocks.size();
  const auto n = static_cast<Eigen::Index>(m);
  BlockCovariance out{Eigen::MatrixXd::Constant(n, n, kNaN), std::vector<bool>(m, false), std::vector<double>(m, 0.0),
                      false};
  if (m == 0) return out;
  // Rank: the eigenvalues of J^T J in the scaled variables. A direction whose
  // eigenvalue is below 1e-12 of the largest changes the residuals by less
  // than a millionth of the best-determined one: the data cannot see it.
  ceres::Problem::EvaluateOptions eo;
  for (const double* b : blocks) eo.parameter_blocks.push_back(const_cast<double*>(b));
  ceres::CRSMatrix jac;
  double cost = 0;
  if (problem.Evaluate(eo, &cost, nullptr, nullptr, &jac)) {
    Eigen::MatrixXd JtJ = Eigen::MatrixXd::Zero(n, n);
    for (int r = 0; r < jac.num_rows; ++r) {
      for (int a = jac.rows[r]; a < jac.rows[r + 1]; ++a) {
        for (int b = jac.rows[r]; b < jac.rows[r + 1]; ++b) {
          JtJ(jac.cols[a], jac.cols[b]) += jac.values[a] * jac.values[b];
        }
      }
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(JtJ);
    const double lambda_max = eig.eigenvalues().cwiseAbs().maxCoeff();
    for (long i = 0; i < long(m); ++i) {
      if (!(eig.eigenvalues()(i) > 1e-12 * lambda_max)) {
        out.rank_deficient = true;
        for (long j = 0; j < long(m); ++j) {
          const double c = std::abs(eig.eigenvectors()(j, i));
          out.null_component[std::size_t(j)] = std::max(out.null_component[std::size_t(j)], c);
          if (c > 0.1) out.in_null_space[std::size_t(j)] = true;
        }
      }
    }
  }
  ceres::Covariance::Options co;
  co.algorithm_type = ceres::DENSE_SVD;
  co.null_space_rank = -1;  // a pseudo-inverse; the null space is flagged above
  co.min_reciprocal_condition_number = 1e-12;
  co.num_threads = 1;
  ceres::Covariance covariance(co);
  if (covariance.Compute(blocks, &problem)) {
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> c(n, n);
    if (covariance.GetCovarianceMatrix(blocks, c.data())) {
      for (long i = 0; i < long(m); ++i) {
        for (long j = 0; j < long(m); ++j) {
          out.cov(i, j) = c(i, j) * variance * scales[std::size_t(i)] * scales[std::size_t(j)];
        }
      }
    }
  }
  return out;
}

HacCovariance hac_scaled(ceres::Problem& problem, const std::vector<ceres::ResidualBlockId>& set_blocks,
                         const std::vector<const double*>& blocks, const std::vector<DataSet>& sets,
                         const std::vector<double>& scales) {
  const auto m = static_cast<Eigen::Index>(blocks.size());
  HacCovariance nan{Eigen::MatrixXd::Constant(m, m, kNaN), 0, 0.0};  // lag and rho as a fit without them has
  if (m == 0) return nan;
  std::vector<Eigen::MatrixXd> jacobians;
  std::vector<Eigen::VectorXd> residuals;
  std::vector<std::vector<bool>> counted;
  for (std::size_t d = 0; d < sets.size(); ++d) {
    ceres::Problem::EvaluateOptions eo;
    for (const double* b : blocks) eo.parameter_blocks.push_back(const_cast<double*>(b));
    eo.residual_blocks = {set_blocks[d]};
    double cost = 0;
    std::vector<double> r;
    ceres::CRSMatrix jac;
    if (!problem.Evaluate(eo, &cost, &r, nullptr, &jac)) return nan;
    Eigen::MatrixXd J = Eigen::MatrixXd::Zero(jac.num_rows, m);
    for (int row = 0; row < jac.num_rows; ++row) {
      for (int a = jac.rows[row]; a < jac.rows[row + 1]; ++a) J(row, jac.cols[a]) = jac.values[a];
    }
    jacobians.push_back(std::move(J));
    residuals.push_back(Eigen::Map<Eigen::VectorXd>(r.data(), Eigen::Index(r.size())));
    std::vector<bool> c(r.size());
    for (std::size_t k = 0; k < r.size(); ++k) c[k] = !sets[d].is_held_out(k);
    counted.push_back(std::move(c));
  }
  HacCovariance hac = hac_covariance(jacobians, residuals, counted);
  for (Eigen::Index i = 0; i < m; ++i) {
    for (Eigen::Index j = 0; j < m; ++j) hac.cov(i, j) *= scales[std::size_t(i)] * scales[std::size_t(j)];
  }
  return hac;
}

}  // namespace hilstand::fit::detail
