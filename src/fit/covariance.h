#pragma once
// The covariance of a fit's free parameter blocks at the optimum, from the
// Ceres problem: the classical one, (J^T J)^-1 times the residual variance,
// with the directions the data cannot see (the null space of J^T J) flagged;
// and the sandwich one of uncertainty.h, from each data set's Jacobian and
// residuals. Both in each block's own unit (the scaled variables times the
// block's scale). Internal to src/fit.

#include <ceres/ceres.h>

#include <Eigen/Dense>
#include <vector>

#include "fit/fit.h"
#include "fit/uncertainty.h"

namespace hilstand::fit::detail {

struct BlockCovariance {
  Eigen::MatrixXd cov;                // NaN where it cannot be had
  std::vector<bool> in_null_space;    // a block with a component above 0.1 along a null direction
  std::vector<double> null_component; // its largest component along one
  bool rank_deficient = false;        // J^T J has a direction below 1e-12 of its largest
};

BlockCovariance block_covariance(ceres::Problem& problem, const std::vector<const double*>& blocks,
                                 const std::vector<double>& scales, double variance);

// The sandwich covariance with the Newey-West correction (uncertainty.h);
// set_blocks[d] is the residual block of sets[d]. NaN where it cannot be had.
HacCovariance hac_scaled(ceres::Problem& problem, const std::vector<ceres::ResidualBlockId>& set_blocks,
                         const std::vector<const double*>& blocks, const std::vector<DataSet>& sets,
                         const std::vector<double>& scales);

}  // namespace hilstand::fit::detail
