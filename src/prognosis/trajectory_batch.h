#pragma once
// Many trajectories of one battery string simulated forward together: the
// inner loop shared by the sigma-point predictor and the completion-probability
// sampler. Each trajectory is one initial state per pack and one scale factor on
// the power demand; every trajectory runs the same equations as
// BatteryModel::step (forward Euler, model/battery_model.h) with one current
// through all packs in series, i = f·P(t) / V_string + V_string / R_p, with P
// the median demand of demand/power_demand.h held over each sample.
//
// Structure of arrays over trajectories (one column per quantity, in one
// arena; the kernel's loops vectorise over them, see trajectory_batch.cc); a
// trajectory that reaches the cut-off is swapped out of the active range, so
// finished ones cost nothing. Buffers grow only when a larger batch or a longer
// horizon is asked for: a step allocates nothing. The trajectories are run in
// blocks that never interact, so a large batch can be spread over threads.

#include <Eigen/Core>
#include <cstddef>
#include <memory>
#include <new>
#include <span>
#include <vector>

#include "demand/power_demand.h"
#include "model/battery_model.h"

namespace hilstand {

struct TrajectoryOutcome {
  bool reached_cutoff = false;
  double end_time_s = 0;  // the interpolated crossing of the cut-off, or the end of the plan
  double soc_at_stop = 0;  // lowest pack SOC at end_time_s (interpolated like the time)
};

struct BatchOptions {
  double dt_s = 0.1;       // integration step
  double cutoff_v = 17.0;  // per pack (paper Section 6)
  // Threads that share the blocks of trajectories (1: the calling thread
  // alone). Each block is run whole by one thread, so the outcomes are the
  // same, bit for bit, whatever the count.
  unsigned threads = 1;
};

// One quantity over all trajectories: a view of one column of the batch's arena.
class BatchColumn {
 public:
  double* data() { return data_; }
  double& operator()(std::ptrdiff_t k) { return data_[k]; }
  Eigen::Map<Eigen::ArrayXd> segment(std::ptrdiff_t begin, std::ptrdiff_t n) { return {data_ + begin, n}; }

 private:
  friend class TrajectoryBatch;
  double* data_ = nullptr;
};

class TrajectoryBatch {
 public:
  // Sets up `count` trajectories for these packs; then fill the initial states
  // with set_state and the demand factors with set_load_factor.
  void reset(std::span<const BatteryModel> packs, std::size_t count);
  void set_state(std::size_t trajectory, std::size_t pack, const BatteryState& x);
  void set_load_factor(std::size_t trajectory, double factor);

  // Simulates every trajectory from t_p to the end of the plan or the cut-off,
  // with the parasitic resistance R_p_ohm across the string (infinity: none).
  // Outcomes are indexed like the trajectories were set.
  const std::vector<TrajectoryOutcome>& run(double t_p_s, const PowerDemand& demand, double R_p_ohm,
                                            const BatchOptions& options);

  std::size_t size() const { return count_; }
  const std::vector<TrajectoryOutcome>& outcomes() const { return outcomes_; }

 private:
  struct PackArrays {
    BatchColumn q_b, q_cp, q_cs;  // state (C)
    BatchColumn V;                // terminal voltage of the present state
    BatchColumn exp_R_cp;         // exp(R_cp2·SOC), Eq. 3, carried from step to step
  };
  // Trajectories are run in blocks that stay in the L1 cache for the whole
  // horizon. Every column is a cache-line multiple apart in one arena, and a
  // block is a whole number of lines, so threads running neighbouring blocks
  // never write to the same line.
  static constexpr std::size_t kBlock = 128;
  static constexpr std::size_t kLineBytes = 64;
  static_assert(kBlock * sizeof(double) % kLineBytes == 0);
  void run_block(std::size_t begin, std::size_t end, double t_p_s, const PowerDemand& demand, double R_p_ohm,
                 const BatchOptions& options);
  void swap_trajectories(std::size_t a, std::size_t b);
  void finish(std::size_t slot, double t_s, double frac, bool reached, int cur);

  std::vector<BatteryModel> models_;
  std::vector<PackArrays> packs_;
  BatchColumn factor_, V_string_, i_a_;
  // The lowest pack voltage and SOC, double-buffered (present state and the
  // previous one, for interpolating a crossing): index cur and 1 - cur.
  BatchColumn V_min_[2], soc_min_[2];
  struct FreeLineAligned {
    void operator()(double* p) const { ::operator delete[](p, std::align_val_t{kLineBytes}); }
  };
  std::unique_ptr<double[], FreeLineAligned> arena_;
  std::size_t arena_doubles_ = 0;
  std::vector<std::size_t> id_;  // slot -> trajectory index
  std::vector<TrajectoryOutcome> outcomes_;
  std::vector<double> power_w_;  // the median demand at each step of the present run
  std::size_t count_ = 0;
};

}  // namespace hilstand
