#include "sim/rig.h"

#include <algorithm>

namespace hilstand::sim {

SimRig::SimRig(const RigConfig& config) : config_(config), faults_(config.faults) {
  channels_.reserve(config.channels.size());
  for (std::size_t c = 0; c < config.channels.size(); ++c) {
    // Each channel has its own noise stream, so adding a channel does not
    // change the readings of the others.
    const std::uint64_t seed = config.seed * 0x9E3779B97F4A7C15ULL + c;
    channels_.emplace_back(config.channels[c], config.noise, seed, config.watchdog.count());
    for (const auto& r : config.channels[c].relays) relays_[r.relay] = {static_cast<int>(c), r.resistance_ohm, false};
  }
}

void SimRig::advance_to(double t_s, WallClock::time_point wall_now) {
  const double h = config_.physics_step.count();
  while (time_s_ < t_s - 1e-12) {
    const double dt = std::min(h, t_s - time_s_);
    // Land exactly on multiples of h where possible, so virtual runs do not drift.
    const double next = dt == h ? time_s_ + h : t_s;
    faults_.update(time_s_, wall_now);
    for (std::size_t c = 0; c < channels_.size(); ++c) {
      channels_[c].step(next - time_s_, next, parasitic_resistance_ohm(c, wall_now));
    }
    time_s_ = next;
  }
  faults_.update(time_s_, wall_now);
}

bool SimRig::command_relay(int relay, bool closed) {
  auto it = relays_.find(relay);
  if (it == relays_.end()) return false;
  it->second.commanded_closed = closed;
  return true;
}

bool SimRig::relay_closed(int relay, WallClock::time_point wall_now) const {
  auto it = relays_.find(relay);
  if (it == relays_.end()) return false;
  return faults_.stuck_relay(relay, wall_now).value_or(it->second.commanded_closed);
}

double SimRig::parasitic_resistance_ohm(std::size_t c, WallClock::time_point wall_now) const {
  std::vector<double> closed;
  for (const auto& [relay, state] : relays_) {
    if (state.channel == static_cast<int>(c) && relay_closed(relay, wall_now)) closed.push_back(state.resistance_ohm);
  }
  return parallel_resistance_ohm(closed);
}

}  // namespace hilstand::sim
