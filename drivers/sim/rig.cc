#include "sim/rig.h"

#include <algorithm>

#include <fmt/format.h>

namespace hilstand::sim {

SimRig::SimRig(const RigConfig& config) : config_(config), faults_(config.faults) {
  channels_.reserve(config.channels.size());
  for (std::size_t c = 0; c < config.channels.size(); ++c) {
    // Each channel has its own noise stream, so adding a channel does not
    // change the readings of the others.
    channels_.emplace_back(config.channels[c], config.noise, channel_seed(config.seed, c), config.watchdog.count());
    for (const auto& r : config.channels[c].relays) relays_[r.relay] = {static_cast<int>(c), r.resistance_ohm, false};
    if (const auto& e = config.channels[c].eload) {
      EloadState& st = eloads_[c];
      st.config = *e;
      st.resistance_ohm = e->max_resistance_ohm;
      st.watchdog_s = e->watchdog.count();
    }
  }
  channel_relays_.resize(channels_.size());
  for (const auto& [relay, state] : relays_) {
    channel_relays_[static_cast<std::size_t>(state.channel)].emplace_back(relay, &state);
  }
}

std::uint64_t SimRig::channel_seed(std::uint64_t seed, std::size_t c) { return seed * 0x9E3779B97F4A7C15ULL + c; }

bool SimRig::renew_channel(std::size_t c, std::uint64_t seed) {
  if (channels_.at(c).stat() == 2) return false;  // a test is active on it
  channels_[c] = SimChannel(config_.channels[c], config_.noise, channel_seed(seed, c), config_.watchdog.count());
  return true;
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
    for (auto& [c, e] : eloads_) {
      // The load's own protection: a host that went silent leaves nothing connected.
      if (e.input_on && e.watchdog_s > 0 && time_s_ - e.last_heard_s >= e.watchdog_s - 1e-9) {
        e.input_on = false;
        ++e.watchdog_trips;
        e.errors.push_back({eload::scpi_code::kWatchdogExpired,
                            fmt::format("Host-loss watchdog expired after {:g} s; input off", e.watchdog_s)});
      }
    }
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

EloadState* SimRig::eload(std::size_t c) {
  auto it = eloads_.find(c);
  return it == eloads_.end() ? nullptr : &it->second;
}

const EloadState* SimRig::eload(std::size_t c) const {
  auto it = eloads_.find(c);
  return it == eloads_.end() ? nullptr : &it->second;
}

void SimRig::eload_heard(std::size_t c) {
  if (EloadState* e = eload(c)) e->last_heard_s = time_s_;
}

bool SimRig::eload_conducting(std::size_t c, WallClock::time_point wall_now) const {
  const EloadState* e = eload(c);
  return e && e->input_on && e->constant_resistance && !faults_.eload_ignores(wall_now);
}

double SimRig::parasitic_resistance_ohm(std::size_t c, WallClock::time_point wall_now) const {
  // The parallel combination (parallel_resistance_ohm), summed in the same
  // order, without building a list: this runs for every channel every step.
  double conductance_s = 0;
  for (const auto& [relay, state] : channel_relays_.at(c)) {
    const bool closed = faults_.stuck_relay(relay, wall_now).value_or(state->commanded_closed);  // relay_closed()
    if (closed) conductance_s += 1.0 / state->resistance_ohm;
  }
  // The load is one more resistance across the same string, in parallel with the relays.
  if (eload_conducting(c, wall_now)) conductance_s += 1.0 / eload(c)->resistance_ohm;
  return conductance_s > 0 ? 1.0 / conductance_s : BatteryString::kOpen;
}

}  // namespace hilstand::sim
