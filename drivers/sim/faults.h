#pragma once
// Fault injection for the simulated rig: what the link to the cycler or the
// relay board should do wrong, and when. Pure: the server passes both clocks in.
//
// A fault starts when the rig's clock (virtual or real) reaches its `at`; its
// `duration` and `delay` then run on the wall clock, because they act on real
// I/O: a client stalled in virtual time could never advance the clock that
// would end the stall.

#include <chrono>
#include <optional>
#include <vector>

#include "sim/rig_file.h"

namespace hilstand::sim {

using WallClock = std::chrono::steady_clock;

// What the I/O layer must do to one link right now.
struct LinkFaults {
  bool refuse = false;                                // a drop with a duration: close new connections at once
  bool stall = false;                                 // read requests, answer none
  std::chrono::duration<double> delay{0};             // answer this late
};

class FaultSchedule {
 public:
  explicit FaultSchedule(std::vector<FaultConfig> faults = {});

  // Adds a fault at run time (the control command); `at` is rig time.
  void add(const FaultConfig& fault);

  // Starts every fault whose `at` has been reached. Call before each decision.
  void update(double rig_time_s, WallClock::time_point wall_now);

  // True once for each drop fault on `target` that has started since the last call.
  bool take_drop(FaultTarget target);
  // True when garbage must precede the next reply: for every reply while a
  // garbage fault with a duration lasts, or once for one without.
  bool take_garbage(FaultTarget target, WallClock::time_point wall_now);
  LinkFaults link(FaultTarget target, WallClock::time_point wall_now) const;
  // The state a stuck relay is held in, if it is stuck now.
  std::optional<bool> stuck_relay(int relay, WallClock::time_point wall_now) const;
  // True while a fault of `kind` (ignore_setpoint, throttle) is active on the cycler.
  bool cycler_misbehaves(FaultKind kind, WallClock::time_point wall_now) const;
  // True while an ignore_eload fault is active: the electronic load conducts nothing.
  bool eload_ignores(WallClock::time_point wall_now) const;
  // What the aux input of pack `pack` (0-based) reports instead of the truth, if an aux_voltage fault is active.
  std::optional<double> aux_voltage(std::size_t pack, WallClock::time_point wall_now) const;
  // The end entries a procedure started now ignores, as (step, index in its
  // ends), from the active ignore_end faults.
  std::vector<std::pair<int, std::size_t>> ignored_ends(WallClock::time_point wall_now) const;

  std::size_t size() const { return entries_.size(); }

 private:
  struct Entry {
    FaultConfig fault;
    std::optional<WallClock::time_point> started;
    bool taken = false;  // a drop, or a one-shot garbage burst, has been acted on
  };
  bool active(const Entry& e, WallClock::time_point wall_now) const;

  std::vector<Entry> entries_;
};

}  // namespace hilstand::sim
