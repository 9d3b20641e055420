#pragma once
// The uncertainty of a fit that does not assume white residuals: the
// sandwich (heteroskedasticity and autocorrelation consistent, Newey-West
// type) covariance with the Parzen window, its width chosen from the
// residuals' lag-1 autocorrelation (Andrews' AR(1) plug-in). README.md, "Uncertainty".
// Internal to src/fit.

#include <Eigen/Dense>
#include <vector>

namespace hilstand::fit::detail {

struct HacCovariance {
  Eigen::MatrixXd cov;   // in the variables of the Jacobians
  int lag = 0;           // the Parzen window, in rows (weights vanish at this lag)
  double rho = 0;        // the residuals' lag-1 autocorrelation, pooled over the sets
};

// jacobians[d] (rows x free) and residuals[d] of data set d at the optimum;
// counted[d][k]: row k was fitted (held-out rows are left out). Sets are
// independent of each other; rows within a set are correlated up to the lag.
HacCovariance hac_covariance(const std::vector<Eigen::MatrixXd>& jacobians,
                             const std::vector<Eigen::VectorXd>& residuals,
                             const std::vector<std::vector<bool>>& counted);

}  // namespace hilstand::fit::detail
