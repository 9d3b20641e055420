#include "prognosis/trajectory_batch.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <system_error>
#include <thread>
#include <utility>

// The Euler step over all live trajectories is compiled three times, for
// AVX-512 (x86-64-v4: 8 doubles per instruction), for AVX2 + FMA (x86-64-v3:
// 4) and for the baseline (SSE2: 2), and the loader picks the one the CPU runs
// (GCC function multi-versioning). The project builds for the baseline, so
// without this the kernel would run at a fraction of the width of the machines
// we have (the probability estimate, measured interleaved on this
// project's AMD EPYC: 82 ms with the AVX2 clone, 64 ms with AVX-512). Eigen chooses its packets at
// compile time from -m flags, so the kernel is plain loops over restrict
// pointers that GCC vectorises for each clone; check with -fopt-info-vec.
// Not under TSan: the loader runs the clone resolver before TSan's runtime is
// up, and the instrumented resolver crashes bin/hilstand at start (SIGSEGV).
#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__gnu_linux__) && \
    !defined(__SANITIZE_THREAD__)
#define HILSTAND_KERNEL_CLONES __attribute__((target_clones("arch=x86-64-v4", "arch=x86-64-v3", "default")))
#else
#define HILSTAND_KERNEL_CLONES
#endif

namespace hilstand {
namespace {

// Steps between exact evaluations of exp(R_cp2·SOC); in between it is carried
// forward by the exponential of the SOC change (see step_pack_impl). The
// carried value drifts by at most the truncation of exp_small, below 3e-14 a
// step at 100 A, so by under 1e-11 over 256 steps; the exact exp of every
// slot every 64 steps cost about 6 % of the probability estimate.
constexpr long kExpReanchorSteps = 256;

// exp(x) for the small |x| of one step's SOC change (|R_cp2 ΔSOC| < 0.02 at
// 100 A): fifth-order Taylor, relative error below x^6/720 < 1e-13. Horner
// with the coefficients as constants: five FMAs (x / 3 would stay a division:
// without -ffast-math GCC turns only exact reciprocals into multiplications).
[[gnu::always_inline]] inline double exp_small(double x) {
  constexpr double c2 = 1.0 / 2, c3 = 1.0 / 6, c4 = 1.0 / 24, c5 = 1.0 / 120;
  return 1.0 + x * (1.0 + x * (c2 + x * (c3 + x * (c4 + x * c5))));
}

// One pack's parameters as the kernel uses them (reciprocals taken once).
struct PackConstants {
  double q_max, inv_C_max, C_b0, C_b1, C_b2, C_b3;
  double C_cp0, C_cp1, C_cp2, inv_C_cp;  // inv_C_cp: when C_cp is constant
  bool C_cp_constant;
  double inv_C_s, inv_R_s, inv_R_self, R_cp0, R_cp1, R_cp2, C_max;
};

PackConstants constants(const BatteryParams& m) {
  PackConstants c{};
  c.q_max = m.q_max_c;
  c.C_max = m.C_max_c;
  c.inv_C_max = 1.0 / m.C_max_c;
  c.C_b0 = m.C_b0_f, c.C_b1 = m.C_b1_f, c.C_b2 = m.C_b2_f, c.C_b3 = m.C_b3_f;
  c.C_cp0 = m.C_cp0_f, c.C_cp1 = m.C_cp1_f, c.C_cp2 = m.C_cp2;
  c.C_cp_constant = m.C_cp1_f == 0.0 || m.C_cp2 == 0.0;  // the default pack: Eq. 2 needs no exp
  c.inv_C_cp = 1.0 / (m.C_cp0_f + m.C_cp1_f);
  c.inv_C_s = 1.0 / m.C_s_f;
  c.inv_R_s = 1.0 / m.R_s_ohm;
  c.inv_R_self = 1.0 / m.R_self_ohm;
  c.R_cp0 = m.R_cp0_ohm, c.R_cp1 = m.R_cp1_ohm, c.R_cp2 = m.R_cp2;
  return c;
}

struct PackView {
  double* q_b;
  double* q_cp;
  double* q_cs;
  double* e;  // exp(R_cp2·SOC)
  double* V;
  PackConstants c;
};

// One forward-Euler step of one pack for every live trajectory (the equations
// of BatteryModel::derivative), then the new state's terminal voltage, folded
// into the string voltage and the lowest pack voltage and SOC. Branch-free:
// kFirst and kConstantCcp are decided per call, not per element. Every array
// is a restrict parameter of the (not inlined) caller: with the pointers read
// from a struct in a loop over packs GCC could not analyse them and left the
// loop scalar.
template <bool kFirst, bool kConstantCcp>
[[gnu::always_inline]] inline void step_pack_impl(long n, const PackConstants& c, double h,
                                                  const double* __restrict i_a, double* __restrict q_b,
                                                  double* __restrict q_cp, double* __restrict q_cs,
                                                  double* __restrict e, double* __restrict V,
                                                  double* __restrict V_string, double* __restrict V_min,
                                                  double* __restrict soc_min) {
  const double dsoc_per_a = -h * c.inv_C_max * c.R_cp2;  // R_cp2 ΔSOC per ampere of i_b
  const double q_max = c.q_max, inv_C_max = c.inv_C_max, inv_C_s = c.inv_C_s, inv_R_s = c.inv_R_s;
  const double inv_R_self = c.inv_R_self, R_cp0 = c.R_cp0, R_cp1 = c.R_cp1;
  const double inv_tau_s = inv_C_s * inv_R_s;  // 1 / (R_s C_s), taken once rather than per element
  const double C_b0 = c.C_b0, C_b1 = c.C_b1, C_b2 = c.C_b2, C_b3 = c.C_b3;
  for (long s = 0; s < n; ++s) {
    const double qb = q_b[s], qcp = q_cp[s], qcs = q_cs[s];
    double inv_C_cp = c.inv_C_cp;
    if constexpr (!kConstantCcp) {
      const double soc = 1.0 - (q_max - qb) * inv_C_max;
      inv_C_cp = 1.0 / (c.C_cp0 + c.C_cp1 * std::exp(c.C_cp2 * soc));  // Eq. 2
    }
    const double i_b = i_a[s] + V[s] * inv_R_self;  // i_b = i + V / R_self
    const double R_cp = R_cp0 + R_cp1 * e[s];       // Eq. 3
    const double qb1 = qb - h * i_b;                               // dq_b/dt = -i_b
    const double qcp1 = qcp + h * (i_b - qcp * inv_C_cp / R_cp);   // dq_cp/dt = i_b - V_cp / R_cp
    const double qcs1 = qcs + h * (i_b - qcs * inv_tau_s);         // dq_cs/dt = i_b - V_cs / R_s
    q_b[s] = qb1;
    q_cp[s] = qcp1;
    q_cs[s] = qcs1;
    e[s] *= exp_small(dsoc_per_a * i_b);  // exp(R_cp2 SOC) follows SOC's change

    const double soc1 = 1.0 - (q_max - qb1) * inv_C_max;                     // Eq. 4
    const double C_b = C_b0 + soc1 * (C_b1 + soc1 * (C_b2 + soc1 * C_b3));  // Eq. 1
    double inv_C_cp1 = c.inv_C_cp;
    if constexpr (!kConstantCcp) inv_C_cp1 = 1.0 / (c.C_cp0 + c.C_cp1 * std::exp(c.C_cp2 * soc1));
    const double v = qb1 / C_b - qcp1 * inv_C_cp1 - qcs1 * inv_C_s;  // V = V_b - V_cp - V_cs
    V[s] = v;
    if constexpr (kFirst) {
      V_string[s] = v;
      V_min[s] = v;
      soc_min[s] = soc1;
    } else {
      V_string[s] += v;
      V_min[s] = std::min(V_min[s], v);
      soc_min[s] = std::min(soc_min[s], soc1);
    }
  }
}

#define HILSTAND_STEP_PACK_PARAMS                                                                                \
  long n, const PackConstants &c, double h, const double *__restrict i_a, double *__restrict q_b,                \
      double *__restrict q_cp, double *__restrict q_cs, double *__restrict e, double *__restrict V,              \
      double *__restrict V_string, double *__restrict V_min, double *__restrict soc_min
#define HILSTAND_STEP_PACK_ARGS n, c, h, i_a, q_b, q_cp, q_cs, e, V, V_string, V_min, soc_min

HILSTAND_KERNEL_CLONES void step_first_pack(HILSTAND_STEP_PACK_PARAMS) {
  step_pack_impl<true, true>(HILSTAND_STEP_PACK_ARGS);
}
HILSTAND_KERNEL_CLONES void step_next_pack(HILSTAND_STEP_PACK_PARAMS) {
  step_pack_impl<false, true>(HILSTAND_STEP_PACK_ARGS);
}
// C_cp varying with SOC (C_cp1, C_cp2 both nonzero): Eq. 2's exp per element, scalar.
void step_first_pack_varying_C_cp(HILSTAND_STEP_PACK_PARAMS) { step_pack_impl<true, false>(HILSTAND_STEP_PACK_ARGS); }
void step_next_pack_varying_C_cp(HILSTAND_STEP_PACK_PARAMS) { step_pack_impl<false, false>(HILSTAND_STEP_PACK_ARGS); }

// The string current of every live trajectory: i = f·P / V_string + V_string / R_p.
HILSTAND_KERNEL_CLONES void string_current(long n, double P_w, double inv_R_p, const double* __restrict factor,
                                           const double* __restrict V_string, double* __restrict i_a) {
  for (long s = 0; s < n; ++s) i_a[s] = factor[s] * P_w / V_string[s] + V_string[s] * inv_R_p;  // + i_p = V / R_p
}

// One step of the string: the current, then every pack. On entry V_string is
// the present string voltage; on return V_string, V_min and soc_min are those
// of the new state.
void euler_step(long n, const PackView* packs, std::size_t pack_count, double P_w, double inv_R_p, double h,
                const double* factor, double* i_a, double* V_string, double* V_min, double* soc_min) {
  string_current(n, P_w, inv_R_p, factor, V_string, i_a);
  for (std::size_t k = 0; k < pack_count; ++k) {
    const PackView& p = packs[k];
    auto* step = p.c.C_cp_constant ? (k == 0 ? step_first_pack : step_next_pack)
                                   : (k == 0 ? step_first_pack_varying_C_cp : step_next_pack_varying_C_cp);
    step(n, p.c, h, i_a, p.q_b, p.q_cp, p.q_cs, p.e, p.V, V_string, V_min, soc_min);
  }
}

// How many live trajectories are at or below the cut-off (a vectorised count,
// so the common case, none, costs one pass and no branch per element).
// Counted in a 64-bit integer, the width of the comparison's mask: a sum of
// doubles would be an in-order reduction, a chain of dependent adds.
HILSTAND_KERNEL_CLONES std::int64_t count_at_or_below(long n, const double* __restrict V_min, double cutoff_v) {
  std::int64_t count = 0;
  for (long s = 0; s < n; ++s) count += V_min[s] <= cutoff_v ? 1 : 0;
  return count;
}

}  // namespace

void TrajectoryBatch::reset(std::span<const BatteryModel> packs, std::size_t count) {
  models_.assign(packs.begin(), packs.end());
  packs_.resize(models_.size());
  const auto n = static_cast<Eigen::Index>(count);
  std::array<BatchColumn*, 7> shared{&factor_, &V_string_, &i_a_, &V_min_[0], &V_min_[1], &soc_min_[0], &soc_min_[1]};
  constexpr std::size_t kPerPack = 5;
  // Whole blocks per column and one line more: every column starts on a line,
  // and the columns do not all sit at the same offset within a page, where
  // the same slot of every column would compete for one set of the L1 cache.
  const std::size_t stride = (count + kBlock - 1) / kBlock * kBlock + kLineBytes / sizeof(double);
  const std::size_t need = stride * (shared.size() + kPerPack * packs_.size());
  if (need > arena_doubles_) {  // grows, never shrinks: a batch of the same size allocates nothing
    arena_.reset(new (std::align_val_t{kLineBytes}) double[need]);
    arena_doubles_ = need;
  }
  double* column = arena_.get();
  for (BatchColumn* a : shared) a->data_ = std::exchange(column, column + stride);
  for (auto& p : packs_) {
    for (BatchColumn* a : {&p.q_b, &p.q_cp, &p.q_cs, &p.V, &p.exp_R_cp}) a->data_ = std::exchange(column, column + stride);
  }
  factor_.segment(0, n).setOnes();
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
    for (BatchColumn* arr : {&p.q_b, &p.q_cp, &p.q_cs, &p.V, &p.exp_R_cp}) std::swap((*arr)(i), (*arr)(j));
  }
  for (BatchColumn* arr : {&factor_, &V_string_, &i_a_, &V_min_[0], &V_min_[1], &soc_min_[0], &soc_min_[1]}) {
    std::swap((*arr)(i), (*arr)(j));
  }
  std::swap(id_[a], id_[b]);
}

void TrajectoryBatch::finish(std::size_t slot, double t_s, double frac, bool reached, int cur) {
  const auto k = static_cast<Eigen::Index>(slot);
  const double soc_now = soc_min_[cur](k), soc_prev = soc_min_[1 - cur](k);
  TrajectoryOutcome& out = outcomes_[id_[slot]];
  out.reached_cutoff = reached;
  out.end_time_s = t_s;
  out.soc_at_stop = reached ? soc_prev + frac * (soc_now - soc_prev) : soc_now;
}

const std::vector<TrajectoryOutcome>& TrajectoryBatch::run(double t_p_s, const PowerDemand& demand, double R_p_ohm,
                                                           const BatchOptions& options) {
  // A block touches only its own slots of every array and the outcomes of its
  // own trajectories, so blocks run concurrently without locks; the threads
  // take the next block from a shared counter.
  const std::size_t blocks = (count_ + kBlock - 1) / kBlock;
  // The demand of every step, looked up once for all blocks.
  const double dt = options.dt_s, end_s = demand.end_s();
  const long steps = t_p_s >= end_s ? 0 : static_cast<long>(std::ceil((end_s - t_p_s) / dt - 1e-9));
  if (power_w_.size() < static_cast<std::size_t>(steps)) power_w_.resize(static_cast<std::size_t>(steps));
  for (long j = 0; j < steps; ++j) {
    const double t = t_p_s + static_cast<double>(j) * dt;
    power_w_[static_cast<std::size_t>(j)] = demand.power_at_w(t + 1e-6 * dt);  // t in floating point: stay on sample k
  }
  std::atomic<std::size_t> next{0};
  auto work = [&] {
    for (std::size_t b = next++; b < blocks; b = next++) {
      run_block(b * kBlock, std::min(count_, (b + 1) * kBlock), t_p_s, demand, R_p_ohm, options);
    }
  };
  const std::size_t helpers = std::min<std::size_t>(std::max(options.threads, 1u), blocks) - (blocks > 0 ? 1 : 0);
  {
    std::vector<std::jthread> pool;
    pool.reserve(helpers);
    try {
      for (std::size_t k = 0; k < helpers; ++k) pool.emplace_back(work);
    } catch (const std::system_error&) {
      // No more threads to be had: the ones started and this one do the rest.
    }
    work();
  }  // joins the helpers
  return outcomes_;
}

void TrajectoryBatch::run_block(std::size_t begin, std::size_t end, double t_p_s, const PowerDemand& demand,
                                double R_p_ohm, const BatchOptions& options) {
  const double dt = options.dt_s;
  const double cutoff = options.cutoff_v;
  const double end_s = demand.end_s();
  const long steps = t_p_s >= end_s ? 0 : static_cast<long>(std::ceil((end_s - t_p_s) / dt - 1e-9));  // as in run
  const double inv_R_p = std::isfinite(R_p_ohm) ? 1.0 / R_p_ohm : 0.0;
  const auto b0 = static_cast<Eigen::Index>(begin);
  long n = static_cast<long>(end - begin);  // active trajectories: slots begin .. begin + n - 1

  std::array<PackView, 8> small{};  // no allocation per call for strings of up to 8 packs
  std::vector<PackView> large(packs_.size() > small.size() ? packs_.size() : 0);
  PackView* views = large.empty() ? small.data() : large.data();
  for (std::size_t p = 0; p < packs_.size(); ++p) {
    PackArrays& a = packs_[p];
    views[p] = {a.q_b.data() + b0, a.q_cp.data() + b0, a.q_cs.data() + b0, a.exp_R_cp.data() + b0,
                a.V.data() + b0, constants(models_[p].params())};
  }

  // Voltages of the initial states (no feedthrough: V depends on the state only).
  int cur = 0;
  {
    const auto nn = static_cast<Eigen::Index>(n);
    for (std::size_t p = 0; p < packs_.size(); ++p) {
      const BatteryModel& m = models_[p];
      PackArrays& a = packs_[p];
      for (Eigen::Index s = b0; s < b0 + nn; ++s) {
        const BatteryState x(a.q_b(s), a.q_cp(s), a.q_cs(s));
        a.V(s) = m.voltage_v(x);
        const double soc = m.soc(x);
        V_string_(s) = p == 0 ? a.V(s) : V_string_(s) + a.V(s);
        V_min_[cur](s) = p == 0 ? a.V(s) : std::min(V_min_[cur](s), a.V(s));
        soc_min_[cur](s) = p == 0 ? soc : std::min(soc_min_[cur](s), soc);
      }
    }
    V_min_[1 - cur].segment(b0, nn) = V_min_[cur].segment(b0, nn);
    soc_min_[1 - cur].segment(b0, nn) = soc_min_[cur].segment(b0, nn);
  }

  for (long j = 0; j <= steps && n > 0; ++j) {
    const double t = j == steps ? end_s : t_p_s + static_cast<double>(j) * dt;
    if (count_at_or_below(n, V_min_[cur].data() + b0, cutoff) > 0) {
      // Backwards, so a slot swapped in from the end has been looked at already.
      for (long s = n - 1; s >= 0; --s) {
        const auto k = b0 + static_cast<Eigen::Index>(s);
        if (V_min_[cur](k) > cutoff) continue;
        double frac = 0;
        double t_cross = t_p_s;
        if (j > 0) {
          const double span = V_min_[1 - cur](k) - V_min_[cur](k);
          frac = span > 0 ? (V_min_[1 - cur](k) - cutoff) / span : 1.0;
          const double t_prev = t_p_s + static_cast<double>(j - 1) * dt;
          t_cross = t_prev + frac * (t - t_prev);
        }
        finish(begin + static_cast<std::size_t>(s), t_cross, frac, true, cur);
        swap_trajectories(begin + static_cast<std::size_t>(s), begin + static_cast<std::size_t>(n - 1));
        --n;
      }
      if (n == 0) break;
    }
    if (j == steps) {
      for (long s = 0; s < n; ++s) finish(begin + static_cast<std::size_t>(s), end_s, 1.0, false, cur);
      break;
    }
    if (j % kExpReanchorSteps == 0) {
      // Exact exp(R_cp2·SOC) of the present states (Eigen's vectorised exp).
      const auto nn = static_cast<Eigen::Index>(n);
      for (std::size_t p = 0; p < packs_.size(); ++p) {
        const PackConstants& c = views[p].c;
        PackArrays& a = packs_[p];
        a.exp_R_cp.segment(b0, nn) = (c.R_cp2 * (1.0 - (c.q_max - a.q_b.segment(b0, nn)) * c.inv_C_max)).exp();
      }
    }
    const double P_w = power_w_[static_cast<std::size_t>(j)];
    const double h = j + 1 == steps ? end_s - t : dt;     // the last step ends on the plan's end
    cur = 1 - cur;  // the present state's minima become the previous ones
    euler_step(n, views, packs_.size(), P_w, inv_R_p, h, factor_.data() + b0, i_a_.data() + b0,
               V_string_.data() + b0, V_min_[cur].data() + b0, soc_min_[cur].data() + b0);
  }
}

}  // namespace hilstand
