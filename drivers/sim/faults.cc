#include "sim/faults.h"

namespace hilstand::sim {

FaultSchedule::FaultSchedule(std::vector<FaultConfig> faults) {
  for (const auto& f : faults) add(f);
}

void FaultSchedule::add(const FaultConfig& fault) { entries_.push_back({fault, std::nullopt, false}); }

void FaultSchedule::update(double rig_time_s, WallClock::time_point wall_now) {
  for (auto& e : entries_) {
    if (!e.started && rig_time_s >= e.fault.at.count() - 1e-9) e.started = wall_now;
  }
}

bool FaultSchedule::active(const Entry& e, WallClock::time_point wall_now) const {
  if (!e.started) return false;
  if (e.fault.duration.count() <= 0) return true;  // until the end
  return wall_now - *e.started < std::chrono::duration_cast<WallClock::duration>(e.fault.duration);
}

bool FaultSchedule::take_drop(FaultTarget target) {
  bool any = false;
  for (auto& e : entries_) {
    if (e.fault.kind == FaultKind::kDrop && e.fault.target == target && e.started && !e.taken) {
      e.taken = true;
      any = true;
    }
  }
  return any;
}

bool FaultSchedule::take_garbage(FaultTarget target, WallClock::time_point wall_now) {
  bool any = false;
  for (auto& e : entries_) {
    if (e.fault.kind != FaultKind::kGarbage || e.fault.target != target || !e.started) continue;
    if (e.fault.duration.count() <= 0) {
      if (!e.taken) any = e.taken = true;
    } else if (active(e, wall_now)) {
      any = true;
    }
  }
  return any;
}

LinkFaults FaultSchedule::link(FaultTarget target, WallClock::time_point wall_now) const {
  LinkFaults l;
  for (const auto& e : entries_) {
    if (e.fault.target != target || !active(e, wall_now)) continue;
    switch (e.fault.kind) {
      case FaultKind::kDrop: l.refuse = l.refuse || e.fault.duration.count() > 0; break;
      case FaultKind::kStall: l.stall = true; break;
      case FaultKind::kDelay: l.delay = std::max(l.delay, e.fault.delay); break;
      default: break;
    }
  }
  return l;
}

std::optional<bool> FaultSchedule::stuck_relay(int relay, WallClock::time_point wall_now) const {
  std::optional<bool> stuck;
  for (const auto& e : entries_) {
    if (e.fault.kind == FaultKind::kStickRelay && e.fault.relay == relay && active(e, wall_now)) {
      stuck = e.fault.stuck_closed;  // the latest one wins
    }
  }
  return stuck;
}

bool FaultSchedule::cycler_misbehaves(FaultKind kind, WallClock::time_point wall_now) const {
  for (const auto& e : entries_) {
    if (e.fault.kind == kind && e.fault.target == FaultTarget::kCycler && active(e, wall_now)) return true;
  }
  return false;
}

bool FaultSchedule::eload_ignores(WallClock::time_point wall_now) const {
  for (const auto& e : entries_) {
    if (e.fault.kind == FaultKind::kIgnoreEload && active(e, wall_now)) return true;
  }
  return false;
}

std::optional<double> FaultSchedule::aux_voltage(std::size_t pack, WallClock::time_point wall_now) const {
  std::optional<double> v;
  for (const auto& e : entries_) {
    if (e.fault.kind == FaultKind::kAuxVoltage && static_cast<std::size_t>(e.fault.pack) == pack + 1 &&
        active(e, wall_now)) {
      v = e.fault.voltage_v;  // the latest one wins
    }
  }
  return v;
}

std::vector<std::pair<int, std::size_t>> FaultSchedule::ignored_ends(WallClock::time_point wall_now) const {
  std::vector<std::pair<int, std::size_t>> ends;
  for (const auto& e : entries_) {
    if (e.fault.kind == FaultKind::kIgnoreEnd && e.fault.step >= 1 && e.fault.entry >= 1 && active(e, wall_now)) {
      ends.emplace_back(e.fault.step, static_cast<std::size_t>(e.fault.entry - 1));
    }
  }
  return ends;
}

}  // namespace hilstand::sim
