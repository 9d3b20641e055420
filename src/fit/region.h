#pragma once
// The region the fit keeps to (README.md, "Bounds"): the constraints that
// couple parameters, evaluated on the fit's scalar type (double or
// ceres::Jet) so that they are one-sided penalties the solver differentiates
// and, where the start lies inside, walls a trial step cannot cross.
// Internal to src/fit.

#include <algorithm>
#include <array>
#include <cmath>

#include "fit/fit.h"
#include "model/battery_model.h"
#include "model/equations.h"

namespace hilstand::fit::detail {

// The parameters on the fit's scalar type, with BatteryParams' names so that
// model/equations.h runs on them.
template <typename T>
struct FitParams {
  T q_max_c, C_max_c, C_b0_f, C_b1_f, C_b2_f, C_b3_f, R_s_ohm, C_s_f, R_cp0_ohm, R_cp1_ohm, R_cp2, C_cp0_f, C_cp1_f,
      C_cp2, R_self_ohm;
};

template <typename T>
constexpr std::array<T FitParams<T>::*, kParamCount> kFitFields = {
    &FitParams<T>::q_max_c,   &FitParams<T>::C_max_c, &FitParams<T>::C_b0_f,  &FitParams<T>::C_b1_f,
    &FitParams<T>::C_b2_f,    &FitParams<T>::C_b3_f,  &FitParams<T>::R_s_ohm, &FitParams<T>::C_s_f,
    &FitParams<T>::R_cp0_ohm, &FitParams<T>::R_cp1_ohm, &FitParams<T>::R_cp2, &FitParams<T>::C_cp0_f,
    &FitParams<T>::C_cp1_f,   &FitParams<T>::C_cp2,   &FitParams<T>::R_self_ohm};

// d(open-circuit voltage)/d(SOC) times C_b^2: C_max C_b - q_b dC_b/dSOC. The
// open-circuit voltage q_b / C_b rises with SOC where this is positive.
template <typename P, typename T>
T ocv_slope_times_cb2(const P& p, const T& soc) {
  const T q_b = p.q_max_c - (1.0 - soc) * p.C_max_c;
  const T dcb = p.C_b1_f + soc * (2.0 * p.C_b2_f + soc * (3.0 * p.C_b3_f));
  return p.C_max_c * equations::C_b(p, soc) - q_b * dcb;
}

// The SOC grid of the walls and of region_problems: 0..1 in steps of 0.005.
inline constexpr int kFineGrid = 201;

// The open-circuit slope the walls keep: C_max C_b - q_b dC_b/dSOC at least
// this fraction of C_max C_b, so that a fit stopped at the wall is still
// strictly increasing for the model's validity check.
inline constexpr double kSlopeMargin = 1e-3;

// True when `p` is inside the region: on the fine grid C_b, C_cp and R_cp
// positive, the open-circuit voltage non-negative at SOC 0 (q_max >= C_max)
// and strictly increasing (by kSlopeMargin), both time constants positive.
template <typename P>
bool inside_region(const P& p) {
  if (!(p.q_max_c - p.C_max_c >= 0.0) || !(p.R_s_ohm * p.C_s_f > 0.0)) return false;
  for (int j = 0; j < kFineGrid; ++j) {
    const auto s = decltype(p.q_max_c)(j / double(kFineGrid - 1));
    if (!(equations::C_b(p, s) > 0.0) || !(equations::C_cp(p, s) > 0.0) || !(equations::R_cp(p, s) > 0.0) ||
        !(ocv_slope_times_cb2(p, s) > kSlopeMargin * p.C_max_c * equations::C_b(p, s))) {
      return false;
    }
  }
  return true;
}

// Physical constraints that couple parameters, as one-sided penalties (zero
// when satisfied with a margin): C_b > 0, C_cp > 0 and R_cp > 0 over SOC 0..1,
// the open-circuit voltage increasing, C_max <= q_max, and the RC time
// constants in the order the start has them and at least the longest time
// step. When the start is inside the region (inside_region), a trial step
// that leaves it is rejected outright (the cost function fails, and
// Levenberg-Marquardt shrinks its step): the fit cannot end outside.
class ConstraintPenalty {
 public:
  static constexpr int kGrid = 11;      // SOC 0, 0.1, ..., 1, for the time constants
  static constexpr int kOcvGrid = 101;  // SOC 0, 0.01, ..., 1, for C_b and the open-circuit slope
  static constexpr int kResiduals = 4 * kGrid + 2 * kOcvGrid + 2;

  // walls: reject trial steps outside the region (only when the start is inside).
  ConstraintPenalty(const BatteryParams& start, const std::array<double, kParamCount>& scales, double weight,
                    double max_dt_s, bool walls)
      : scales_(scales), weight_(weight), max_dt_s_(max_dt_s), walls_(walls && inside_region(start)) {
    const BatteryModel m(start);
    for (int j = 0; j < kGrid; ++j) {
      const double soc = j / double(kGrid - 1);
      const double tau_cp = m.R_cp(soc) * m.C_cp(soc);
      const double tau_s = start.R_s_ohm * start.C_s_f;
      tau_s_first_[j] = tau_s >= tau_cp;
      tau_ref_s_ = std::max(tau_ref_s_, std::max(tau_s, tau_cp));
      C_cp_ref_f_ = std::max(C_cp_ref_f_, std::abs(m.C_cp(soc)));
      R_cp_ref_ohm_ = std::max(R_cp_ref_ohm_, std::abs(m.R_cp(soc)));
    }
    for (int j = 0; j < kOcvGrid; ++j) C_b_ref_f_ = std::max(C_b_ref_f_, std::abs(m.C_b(j / double(kOcvGrid - 1))));
    slope_ref_ = std::abs(start.C_max_c) * C_b_ref_f_;
  }

  bool walls() const { return walls_; }

  template <typename T>
  bool operator()(T const* const* x, T* r) const {
    FitParams<T> p;
    for (std::size_t k = 0; k < kParamCount; ++k) p.*(kFitFields<T>[k]) = x[k][0] * scales_[k];
    if (walls_ && !inside_region(p)) return false;
    // max(0, margin - value / reference): the margin keeps the quantity off zero.
    auto below = [&](const T& v, double ref) {
      const T d = 1e-3 - v / ref;
      return d > T(0.0) ? T(weight_) * d : T(0.0);
    };
    int i = 0;
    for (int j = 0; j < kGrid; ++j) {
      const T s(j / double(kGrid - 1));
      r[i++] = below(equations::C_cp(p, s), C_cp_ref_f_);
      r[i++] = below(equations::R_cp(p, s), R_cp_ref_ohm_);
      const T gap = p.R_s_ohm * p.C_s_f - equations::R_cp(p, s) * equations::C_cp(p, s);
      r[i++] = below(tau_s_first_[j] ? gap : -gap, tau_ref_s_);
      r[i++] = below(equations::R_cp(p, s) * equations::C_cp(p, s) - max_dt_s_, max_dt_s_);
    }
    for (int j = 0; j < kOcvGrid; ++j) {
      const T s(j / double(kOcvGrid - 1));
      r[i++] = below(equations::C_b(p, s), C_b_ref_f_);
      r[i++] = below(ocv_slope_times_cb2(p, s) - kSlopeMargin * p.C_max_c * equations::C_b(p, s), slope_ref_);
    }
    r[i++] = below(p.R_s_ohm * p.C_s_f - max_dt_s_, max_dt_s_);
    r[i++] = below(p.q_max_c - p.C_max_c, scales_[static_cast<std::size_t>(Param::kQMax)]);
    return true;
  }

 private:
  std::array<double, kParamCount> scales_;
  double weight_;
  double max_dt_s_;
  bool walls_;
  std::array<bool, kGrid> tau_s_first_{};
  double tau_ref_s_ = 0, C_b_ref_f_ = 0, C_cp_ref_f_ = 0, R_cp_ref_ohm_ = 0, slope_ref_ = 0;
};

}  // namespace hilstand::fit::detail
