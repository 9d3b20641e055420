#pragma once
// The simulated test stand (paper Section 7, Fig. 9): cycler channels, each
// sinking current from its own battery string, and one relay board whose
// relays switch parasitic resistors across those strings. No I/O and no clock
// of its own: the server advances it, to the wall clock or to the virtual time
// the client asks for.

#include <algorithm>
#include <chrono>
#include <cstdint>
#include <deque>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "eload/scpi_codec.h"
#include "sim/faults.h"
#include "sim/rig_file.h"
#include "sim/sim_channel.h"

namespace hilstand::sim {

struct RelayState {
  int channel = 0;            // cycler channel whose string it is across
  double resistance_ohm = 0;
  bool commanded_closed = false;  // what the board was last told
};

// A channel's electronic load as the simulated device holds it (driven over
// SCPI by EloadService). Its host-loss watchdog runs on the rig clock.
struct EloadState {
  EloadConfig config;
  bool constant_resistance = true;  // FUNC RES (the only mode simulated)
  bool input_on = false;
  double resistance_ohm = 0;        // RES; the maximum at power-up
  double watchdog_s = 0;            // SYST:WDOG; from the rig file at power-up
  double last_heard_s = 0;          // rig time of the last byte from a host
  std::deque<eload::ScpiError> errors;  // SYST:ERR? pops the oldest
  std::uint64_t watchdog_trips = 0;
};

class SimRig {
 public:
  explicit SimRig(const RigConfig& config);
  SimRig(const SimRig&) = delete;
  SimRig& operator=(const SimRig&) = delete;

  const RigConfig& config() const { return config_; }
  // How far the physics has been advanced.
  double time_s() const { return time_s_; }
  // The rig's clock, which commands are stamped with (the throttle, the
  // watchdog's start, TestTime's origin): time_s(), or later when the real-time
  // server moved it on without stepping the physics (set_clock). In virtual
  // time the two are always equal.
  double clock_s() const { return std::max(time_s_, clock_s_); }
  void set_clock(double t_s) { clock_s_ = t_s; }

  // Advances the physics to rig time t_s in steps of at most the rig's
  // physics_step (a last, shorter step lands exactly on t_s). Going back is a no-op.
  void advance_to(double t_s, WallClock::time_point wall_now);

  std::size_t channel_count() const { return channels_.size(); }
  // Channel c's own noise stream for a rig seed: each channel has its own,
  // so adding a channel does not change the readings of the others.
  static std::uint64_t channel_seed(std::uint64_t seed, std::size_t c);
  // Makes channel c what a simulator started with --seed `seed` has there:
  // its packs as the rig file describes them, at their initial state of
  // charge, with that seed's noise stream. For parallel runs on one
  // simulator, each with its experiment's seed. False (nothing changed)
  // while a test is active on the channel.
  bool renew_channel(std::size_t c, std::uint64_t seed);
  SimChannel& channel(std::size_t c) { return channels_.at(c); }
  const SimChannel& channel(std::size_t c) const { return channels_.at(c); }

  // The relay board: returns false for a relay the rig does not have.
  bool command_relay(int relay, bool closed);
  // What the relay really is (a stuck relay ignores commands).
  bool relay_closed(int relay, WallClock::time_point wall_now) const;
  const std::map<int, RelayState>& relays() const { return relays_; }
  // The resistance across channel c's string now (BatteryString::kOpen when none).
  double parasitic_resistance_ohm(std::size_t c, WallClock::time_point wall_now) const;

  // Channel c's electronic load; nullptr when the rig file gives it none.
  EloadState* eload(std::size_t c);
  const EloadState* eload(std::size_t c) const;
  // Something arrived from a host: the load's watchdog starts again.
  void eload_heard(std::size_t c);
  // Whether channel c's load conducts now (input on and not ignoring it).
  bool eload_conducting(std::size_t c, WallClock::time_point wall_now) const;

  // Real time: how far the physics lagged the wall clock when the server
  // caught it up (a late tick: more than late_s behind). Counted, not acted on.
  void record_lag(double lag_s, double late_s) {
    if (lag_s > late_s) ++late_ticks_;
    max_lag_s_ = std::max(max_lag_s_, lag_s);
  }
  std::uint64_t late_ticks() const { return late_ticks_; }
  double max_lag_s() const { return max_lag_s_; }

  FaultSchedule& faults() { return faults_; }
  const FaultSchedule& faults() const { return faults_; }

 private:
  RigConfig config_;
  std::vector<SimChannel> channels_;
  std::map<int, RelayState> relays_;
  // Each channel's relays, in relay-number order (the order of relays_), so a
  // physics step finds a string's resistors without walking the whole board.
  std::vector<std::vector<std::pair<int, const RelayState*>>> channel_relays_;
  std::map<std::size_t, EloadState> eloads_;
  FaultSchedule faults_;
  double time_s_ = 0;
  double clock_s_ = 0;
  std::uint64_t late_ticks_ = 0;
  double max_lag_s_ = 0;
};

}  // namespace hilstand::sim
