#pragma once
// Real-time pacing of the 10 Hz loop on the steady clock: tick k starts at
// start + k * period, however long the previous tick took, so lateness never
// accumulates. A late tick is not skipped: it runs at once and its lateness is
// returned for the record; a tick more than a period late re-bases the schedule.

#include <chrono>
#include <optional>
#include <thread>

#include "runner/stand.h"

namespace hilstand {

class SteadyPacer : public Pacer {
 public:
  // A tick more than `rebase_after` late moves the schedule on from it
  // (default: a period). Runs in parallel use 0: their set points of a tick go
  // out together after every run's processing, so a tick delayed once delays
  // every later set point by the cycler's 100 ms rule, and a schedule that
  // stayed put would count every later tick late by that one delay.
  explicit SteadyPacer(std::chrono::nanoseconds period, std::optional<std::chrono::nanoseconds> rebase_after = {})
      : period_(period), rebase_after_(rebase_after.value_or(period)), start_(std::chrono::steady_clock::now()) {}

  std::chrono::nanoseconds wait_for_tick(long tick) override {
    const auto due = start_ + tick * period_;
    std::this_thread::sleep_until(due);
    const auto late = std::chrono::steady_clock::now() - due;
    // More than a period late (a stall, or an outage and a reconnect): the
    // cycler's 100 ms rule forbids catching up, so the schedule moves on from
    // here rather than count every later tick late by the outage.
    if (late > rebase_after_) start_ += late;
    return late.count() > 0 ? late : std::chrono::nanoseconds(0);
  }
  bool real_time() const override { return true; }

 private:
  std::chrono::nanoseconds period_;
  std::chrono::nanoseconds rebase_after_;
  std::chrono::steady_clock::time_point start_;
};

}  // namespace hilstand
