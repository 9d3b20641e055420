#include "prognosis/trajectory_batch.h"

#include <algorithm>
#include <cmath>
#include <utility>

namespace hilstand {
namespace {

// Steps between exact evaluations of exp(R_cp2·SOC); in between it is carried
// forward by the exponential of the SOC change (see run_block).
constexpr long kExpReanchorSteps = 64;

// exp(x) for the small |x| of one step's SOC change (|R_cp2 ΔSOC| < 0.02 at
// 100 A): fifth-order Taylor, relative error below x^6/720 < 1e-13.
inline double exp_small(double x) { return 1.0 + x * (1.0 + x * 0.5 * (1.0 + x / 3.0 * (1.0 + x * 0.25 * (1.0 + x * 0.2)))); }

}  // namespace

void TrajectoryBatch::reset(std::span<const BatteryModel> packs, std::size_t count) {
  models_.assign(packs.begin(), packs.end());
  packs_.resize(models_.size());
  const auto n = static_cast<Eigen::Index>(count);
  auto grow = [n](Eigen::ArrayXd& a) {
    if (a.size() < n) a.resize(n);
  };
  for (auto& p : packs_) {
    for (Eigen::ArrayXd* a : {&p.q_b, &p.q_cp, &p.q_cs, &p.soc, &p.V, &p.V_cp, &p.V_cs, &p.exp_R_cp}) grow(*a);
  }
  for (Eigen::ArrayXd* a : {&factor_, &V_string_, &V_min_, &V_min_prev_, &soc_min_prev_, &i_a_}) grow(*a);
  factor_.head(n).setOnes();
  id_.resize(count);
  for (std::size_t k = 0; k < count; ++k) id_[k] = k;
  outcomes_.assign(count, TrajectoryOutcome{});
  count_ = count;
}

void TrajectoryBatch::set_state(std::size_t trajectory, std::size_t pack, const BatteryState& x) {
  const auto k = static_cast<Eigen::Index>(trajectory);
  packs_[pack].q_b(k) = x.q_b_c();
  packs_[pack].q_cp(k) = x.q_cp_c();
  packs_[pack].q_cs(k) = x.q_cs_c();
}

void TrajectoryBatch::set_load_factor(std::size_t trajectory, double factor) {
  factor_(static_cast<Eigen::Index>(trajectory)) = factor;
}

void TrajectoryBatch::swap_trajectories(std::size_t a, std::size_t b) {
  const auto i = static_cast<Eigen::Index>(a), j = static_cast<Eigen::Index>(b);
  for (auto& p : packs_) {
    for (Eigen::ArrayXd* arr : {&p.q_b, &p.q_cp, &p.q_cs, &p.soc, &p.V, &p.V_cp, &p.V_cs, &p.exp_R_cp}) {
      std::swap((*arr)(i), (*arr)(j));
    }
  }
  for (Eigen::ArrayXd* arr : {&factor_, &V_string_, &V_min_, &V_min_prev_, &soc_min_prev_, &i_a_}) {
    std::swap((*arr)(i), (*arr)(j));
  }
  std::swap(id_[a], id_[b]);
}

void TrajectoryBatch::finish(std::size_t slot, double t_s, double frac, bool reached) {
  const auto k = static_cast<Eigen::Index>(slot);
  double soc_now = packs_[0].soc(k);
  for (std::size_t p = 1; p < packs_.size(); ++p) soc_now = std::min(soc_now, packs_[p].soc(k));
  TrajectoryOutcome& out = outcomes_[id_[slot]];
  out.reached_cutoff = reached;
  out.end_time_s = t_s;
  out.soc_at_stop = reached ? soc_min_prev_(k) + frac * (soc_now - soc_min_prev_(k)) : soc_now;
}

const std::vector<TrajectoryOutcome>& TrajectoryBatch::run(double t_p_s, const PowerDemand& demand, double R_p_ohm,
                                                           const BatchOptions& options) {
  for (std::size_t b = 0; b < count_; b += kBlock) run_block(b, std::min(count_, b + kBlock), t_p_s, demand, R_p_ohm, options);
  return outcomes_;
}

void TrajectoryBatch::run_block(std::size_t begin, std::size_t end, double t_p_s, const PowerDemand& demand,
                                double R_p_ohm, const BatchOptions& options) {
  const double dt = options.dt_s;
  const double cutoff = options.cutoff_v;
  const double end_s = demand.end_s();
  const long steps = t_p_s >= end_s ? 0 : static_cast<long>(std::ceil((end_s - t_p_s) / dt - 1e-9));
  const double inv_R_p = std::isfinite(R_p_ohm) ? 1.0 / R_p_ohm : 0.0;
  const auto b0 = static_cast<Eigen::Index>(begin);
  long n = static_cast<long>(end - begin);  // active trajectories: slots begin .. begin + n - 1

  double* __restrict V_string = V_string_.data() + b0;
  double* __restrict V_min = V_min_.data() + b0;
  double* __restrict V_min_prev = V_min_prev_.data() + b0;
  double* __restrict soc_min_prev = soc_min_prev_.data() + b0;
  double* __restrict i_a = i_a_.data() + b0;
  const double* __restrict factor = factor_.data() + b0;

  for (long j = 0; j <= steps && n > 0; ++j) {
    const double t = j == steps ? end_s : t_p_s + static_cast<double>(j) * dt;
    const bool reanchor = j % kExpReanchorSteps == 0;
    // Terminal voltages of the present states (no feedthrough: V depends on x only).
    for (std::size_t p = 0; p < packs_.size(); ++p) {
      // Parameters as locals and restrict pointers: otherwise a store to a state
      // array may alias the parameters, and the loops neither hoist nor vectorise.
      const BatteryParams m = models_[p].params();
      PackArrays& a = packs_[p];
      const double* __restrict q_b = a.q_b.data() + b0;
      const double* __restrict q_cp = a.q_cp.data() + b0;
      const double* __restrict q_cs = a.q_cs.data() + b0;
      double* __restrict soc = a.soc.data() + b0;
      double* __restrict V = a.V.data() + b0;
      double* __restrict V_cp = a.V_cp.data() + b0;
      double* __restrict V_cs = a.V_cs.data() + b0;
      const double q_max = m.q_max_c, C_b0 = m.C_b0_f, C_b1 = m.C_b1_f, C_b2 = m.C_b2_f, C_b3 = m.C_b3_f;
      const double inv_C_max = 1.0 / m.C_max_c, inv_C_s = 1.0 / m.C_s_f;
      const bool C_cp_constant = m.C_cp1_f == 0.0 || m.C_cp2 == 0.0;
      const double inv_C_cp = 1.0 / (m.C_cp0_f + m.C_cp1_f);
      for (long s = 0; s < n; ++s) {
        soc[s] = 1.0 - (q_max - q_b[s]) * inv_C_max;                          // Eq. 4
        const double C_b = C_b0 + soc[s] * (C_b1 + soc[s] * (C_b2 + soc[s] * C_b3));  // Eq. 1
        V_cp[s] = q_cp[s] * inv_C_cp;
        V_cs[s] = q_cs[s] * inv_C_s;
        V[s] = q_b[s] / C_b - V_cp[s] - V_cs[s];  // V = V_b - V_cp - V_cs
      }
      if (!C_cp_constant) {
        for (long s = 0; s < n; ++s) V_cp[s] = q_cp[s] / (m.C_cp0_f + m.C_cp1_f * std::exp(m.C_cp2 * soc[s]));  // Eq. 2
        for (long s = 0; s < n; ++s) V[s] = q_b[s] / (m.C_b0_f + soc[s] * (m.C_b1_f + soc[s] * (m.C_b2_f + soc[s] * m.C_b3_f))) - V_cp[s] - V_cs[s];
      }
      if (reanchor) {
        double* __restrict e = a.exp_R_cp.data() + b0;
        const double R_cp2 = m.R_cp2;
        for (long s = 0; s < n; ++s) e[s] = std::exp(R_cp2 * soc[s]);
      }
      if (p == 0) {
        for (long s = 0; s < n; ++s) V_string[s] = V_min[s] = V[s];
      } else {
        for (long s = 0; s < n; ++s) {
          V_string[s] += V[s];
          V_min[s] = std::min(V_min[s], V[s]);
        }
      }
    }

    bool any_crossed = false;
    for (long s = 0; s < n; ++s) any_crossed |= V_min[s] <= cutoff;
    if (any_crossed) {
      // Backwards, so a slot swapped in from the end has been looked at already.
      for (long s = n - 1; s >= 0; --s) {
        if (V_min[s] > cutoff) continue;
        double frac = 0;
        double t_cross = t_p_s;
        if (j > 0) {
          const double span = V_min_prev[s] - V_min[s];
          frac = span > 0 ? (V_min_prev[s] - cutoff) / span : 1.0;
          const double t_prev = t_p_s + static_cast<double>(j - 1) * dt;
          t_cross = t_prev + frac * (t - t_prev);
        }
        finish(begin + static_cast<std::size_t>(s), t_cross, frac, true);
        swap_trajectories(begin + static_cast<std::size_t>(s), begin + static_cast<std::size_t>(n - 1));
        --n;
      }
      if (n == 0) break;
    }
    if (j == steps) {
      for (long s = 0; s < n; ++s) finish(begin + static_cast<std::size_t>(s), end_s, 1.0, false);
      break;
    }

    // Keep the voltage and the lowest pack SOC for interpolating a crossing within the next step.
    for (long s = 0; s < n; ++s) V_min_prev[s] = V_min[s];
    for (std::size_t p = 0; p < packs_.size(); ++p) {
      const double* __restrict soc = packs_[p].soc.data() + b0;
      if (p == 0) {
        for (long s = 0; s < n; ++s) soc_min_prev[s] = soc[s];
      } else {
        for (long s = 0; s < n; ++s) soc_min_prev[s] = std::min(soc_min_prev[s], soc[s]);
      }
    }

    // One forward-Euler step of every pack under the string current.
    const double P_w = demand.power_at_w(t + 1e-6 * dt);  // t = t_p + j·dt in floating point: stay on sample k
    for (long s = 0; s < n; ++s) i_a[s] = factor[s] * P_w / V_string[s] + V_string[s] * inv_R_p;  // + i_p = V / R_p
    const double h = j + 1 == steps ? end_s - t : dt;  // the last step ends on the plan's end
    for (std::size_t p = 0; p < packs_.size(); ++p) {
      const BatteryParams& m = models_[p].params();
      PackArrays& a = packs_[p];
      double* __restrict q_b = a.q_b.data() + b0;
      double* __restrict q_cp = a.q_cp.data() + b0;
      double* __restrict q_cs = a.q_cs.data() + b0;
      double* __restrict e = a.exp_R_cp.data() + b0;
      const double* __restrict V = a.V.data() + b0;
      const double* __restrict V_cp = a.V_cp.data() + b0;
      const double* __restrict V_cs = a.V_cs.data() + b0;
      const double inv_R_self = 1.0 / m.R_self_ohm, inv_R_s = 1.0 / m.R_s_ohm;
      const double R_cp0 = m.R_cp0_ohm, R_cp1 = m.R_cp1_ohm;
      const double dsoc_per_a = -h / m.C_max_c * m.R_cp2;  // R_cp2 ΔSOC per ampere of i_b
      for (long s = 0; s < n; ++s) {
        const double i_b = i_a[s] + V[s] * inv_R_self;  // i_b = i + V / R_self
        const double R_cp = R_cp0 + R_cp1 * e[s];  // Eq. 3
        q_b[s] -= h * i_b;                                // dq_b/dt = -i_b
        q_cp[s] += h * (i_b - V_cp[s] / R_cp);            // dq_cp/dt = i_b - V_cp / R_cp
        q_cs[s] += h * (i_b - V_cs[s] * inv_R_s);         // dq_cs/dt = i_b - V_cs / R_s
        e[s] *= exp_small(dsoc_per_a * i_b);              // exp(R_cp2 SOC) follows SOC's change
      }
    }
  }
}

}  // namespace hilstand
