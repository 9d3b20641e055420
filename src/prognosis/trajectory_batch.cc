#include "prognosis/trajectory_batch.h"

#include <algorithm>
#include <cmath>
#include <utility>

namespace hilstand {

void TrajectoryBatch::reset(std::span<const BatteryModel> packs, std::size_t count) {
  models_.assign(packs.begin(), packs.end());
  packs_.resize(models_.size());
  const auto n = static_cast<Eigen::Index>(count);
  auto grow = [n](Eigen::ArrayXd& a) {
    if (a.size() < n) a.resize(n);
  };
  for (auto& p : packs_) {
    for (Eigen::ArrayXd* a : {&p.q_b, &p.q_cp, &p.q_cs, &p.soc, &p.V_cp, &p.V_cs, &p.V, &p.R_cp, &p.C_cp, &p.i_b}) grow(*a);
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
    for (Eigen::ArrayXd* arr : {&p.q_b, &p.q_cp, &p.q_cs, &p.soc, &p.V_cp, &p.V_cs, &p.V, &p.R_cp, &p.C_cp, &p.i_b}) {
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
  const double dt = options.dt_s;
  const double cutoff = options.cutoff_v;
  const double end_s = demand.end_s();
  const long steps = t_p_s >= end_s ? 0 : static_cast<long>(std::ceil((end_s - t_p_s) / dt - 1e-9));
  const bool parasitic = std::isfinite(R_p_ohm);
  Eigen::Index n = static_cast<Eigen::Index>(count_);

  for (long j = 0; j <= steps && n > 0; ++j) {
    const double t = j == steps ? end_s : t_p_s + static_cast<double>(j) * dt;
    // Terminal voltages of the present states (no feedthrough: V depends on x only).
    for (std::size_t p = 0; p < packs_.size(); ++p) {
      const BatteryParams& m = models_[p].params();
      PackArrays& a = packs_[p];
      a.soc.head(n) = 1.0 - (m.q_max_c - a.q_b.head(n)) / m.C_max_c;  // Eq. 4
      // Eq. 1 inside V_b = q_b / C_b
      a.V.head(n) = a.q_b.head(n) /
                    (m.C_b0_f + a.soc.head(n) * (m.C_b1_f + a.soc.head(n) * (m.C_b2_f + a.soc.head(n) * m.C_b3_f)));
      if (m.C_cp1_f == 0.0 || m.C_cp2 == 0.0) {
        a.C_cp.head(n).setConstant(m.C_cp0_f + m.C_cp1_f);  // Eq. 2 with no SOC dependence
      } else {
        a.C_cp.head(n) = m.C_cp0_f + m.C_cp1_f * (m.C_cp2 * a.soc.head(n)).exp();  // Eq. 2
      }
      a.V_cp.head(n) = a.q_cp.head(n) / a.C_cp.head(n);
      a.V_cs.head(n) = a.q_cs.head(n) / m.C_s_f;
      a.V.head(n) -= a.V_cp.head(n) + a.V_cs.head(n);  // V = V_b - V_cp - V_cs
      if (p == 0) {
        V_string_.head(n) = a.V.head(n);
        V_min_.head(n) = a.V.head(n);
      } else {
        V_string_.head(n) += a.V.head(n);
        V_min_.head(n) = V_min_.head(n).min(a.V.head(n));
      }
    }

    if ((V_min_.head(n) <= cutoff).any()) {
      // Backwards, so a slot swapped in from the end has been looked at already.
      for (Eigen::Index s = n - 1; s >= 0; --s) {
        if (V_min_(s) > cutoff) continue;
        double frac = 0;
        double t_cross = t_p_s;
        if (j > 0) {
          const double span = V_min_prev_(s) - V_min_(s);
          frac = span > 0 ? (V_min_prev_(s) - cutoff) / span : 1.0;
          const double t_prev = t_p_s + static_cast<double>(j - 1) * dt;
          t_cross = t_prev + frac * (t - t_prev);
        }
        finish(static_cast<std::size_t>(s), t_cross, frac, true);
        swap_trajectories(static_cast<std::size_t>(s), static_cast<std::size_t>(n - 1));
        --n;
      }
      if (n == 0) break;
    }
    if (j == steps) {
      for (Eigen::Index s = 0; s < n; ++s) finish(static_cast<std::size_t>(s), end_s, 1.0, false);
      break;
    }

    // Keep the voltage and the lowest pack SOC for interpolating a crossing within the next step.
    V_min_prev_.head(n) = V_min_.head(n);
    soc_min_prev_.head(n) = packs_[0].soc.head(n);
    for (std::size_t p = 1; p < packs_.size(); ++p) {
      soc_min_prev_.head(n) = soc_min_prev_.head(n).min(packs_[p].soc.head(n));
    }

    // One forward-Euler step of every pack under the string current.
    const double P_w = demand.power_at_w(t + 1e-6 * dt);  // t = t_p + j·dt in floating point: stay on sample k
    i_a_.head(n) = factor_.head(n) * P_w / V_string_.head(n);
    if (parasitic) i_a_.head(n) += V_string_.head(n) / R_p_ohm;  // i_p = V / R_p (Eq. 14 read forwards)
    const double h = j + 1 == steps ? end_s - t : dt;             // the last step ends on the plan's end
    for (std::size_t p = 0; p < packs_.size(); ++p) {
      const BatteryParams& m = models_[p].params();
      PackArrays& a = packs_[p];
      a.R_cp.head(n) = m.R_cp0_ohm + m.R_cp1_ohm * (m.R_cp2 * a.soc.head(n)).exp();  // Eq. 3
      a.i_b.head(n) = i_a_.head(n) + a.V.head(n) / m.R_self_ohm;                      // i_b = i + V / R_self
      a.q_b.head(n) -= h * a.i_b.head(n);                                             // dq_b/dt = -i_b
      a.q_cp.head(n) += h * (a.i_b.head(n) - a.V_cp.head(n) / a.R_cp.head(n));       // dq_cp/dt
      a.q_cs.head(n) += h * (a.i_b.head(n) - a.V_cs.head(n) / m.R_s_ohm);            // dq_cs/dt
    }
  }
  return outcomes_;
}

}  // namespace hilstand
