#pragma once
// Real-time pacing of the 10 Hz loop on the steady clock: tick k starts at
// start + k * period, however long the previous tick took, so lateness never
// accumulates. A late tick is not skipped: it runs at once and its lateness is
// returned for the record; a tick more than a period late re-bases the schedule.

#include <chrono>
#include <thread>

#include "runner/stand.h"

namespace hilstand {

class SteadyPacer : public Pacer {
 public:
  explicit SteadyPacer(std::chrono::nanoseconds period) : period_(period), start_(std::chrono::steady_clock::now()) {}

  std::chrono::nanoseconds wait_for_tick(long tick) override {
    const auto due = start_ + tick * period_;
    std::this_thread::sleep_until(due);
    const auto late = std::chrono::steady_clock::now() - due;
    // More than a period late (a stall, or an outage and a reconnect): the
    // cycler's 100 ms rule forbids catching up, so the schedule moves on from
    // here rather than count every later tick late by the outage.
    if (late > period_) start_ += late;
    return late.count() > 0 ? late : std::chrono::nanoseconds(0);
  }
  bool real_time() const override { return true; }

 private:
  std::chrono::nanoseconds period_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace hilstand
