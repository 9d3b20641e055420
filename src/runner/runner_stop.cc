// The runner's stop (Runner::stop_safely): output off, every relay open, the
// stand read to show it, and the record's last rows saying so. Split from
// runner.cc along that seam.
#include "runner/runner.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>

#include "runner/set_point_source.h"

namespace hilstand {
namespace {

// At the stop, ticks to wait for a prediction still being made (a minute at 10 Hz).
constexpr int kFinishWaitTicks = 600;

}  // namespace

Task<> Runner::stop_safely(RunResult& result) {
  machine_.transition(RunState::kStopping);
  // Each step runs even when an earlier one fails; the drivers bound each in time.
  std::vector<std::string> problems;
  bool output_off = true;
  try {
    cycler_.output_off();
  } catch (const std::exception& e) {
    output_off = false;
    problems.push_back(fmt::format("output off failed ({}); the cycler's watchdog stops it", e.what()));
  }
  bool relays_opened = true;
  try {
    load_.open_all();
  } catch (const std::exception& e) {
    relays_opened = false;
    problems.push_back(fmt::format("opening the relays failed ({})", e.what()));
  }
  // Believe the stand only as far as it can be measured: the board answers
  // nothing, so the battery current says whether a resistor is still across.
  // A stand that was prepared is read either way, for the record's final sample.
  std::string unsafe_note;
  if (plan_ && (energised_ || !relays_opened || started_)) {
    const bool judge = energised_ || !relays_opened;
    Task<StopCheck> verify = verify_safe(*plan_, relays_opened, judge);
    const StopCheck check = co_await verify;
    if (check.unsafe) {
      result.left_unsafe = true;
      result.outcome = RunOutcome::kUnsafeStop;
      unsafe_note = check.note;
    } else if (!check.note.empty() && judge) {
      problems.push_back(check.note);
    }
    if (!recorder_failed_) {
      try {
        if (judge) {
          recorder_.event({now_s_, check.unsafe ? EventKind::kError : EventKind::kInfo,
                           check.note.empty() ? std::string("stop verified: no current through the string") : check.note});
        }
        if (check.final_sample) {
          // Stored and analysed like every sample, so that a re-analysis of
          // the stored samples reproduces the live one row for row.
          recorder_.final_sample(*check.final_sample);
          apply(analysis_.on_sample(*check.final_sample));
        }
      } catch (const std::exception& e) {
        recorder_failed_ = true;
        recorder_error_ = e.what();
      }
    }
    final_check_ = check;
  }
  if (!recorder_failed_ && source_) {
    // The step in progress when the run ended, ended for the run's reason.
    try {
      if (auto row = source_->close(last_sample_s_, result.reason)) recorder_.step(*row);
    } catch (const std::exception& e) {
      recorder_failed_ = true;
      recorder_error_ = e.what();
    }
  }
  // A prediction still being made (on a worker, in real time): waited for a
  // tick at a time, the stand already safe, so that runs sharing the loop are
  // not held (at most kFinishWaitTicks; finish() then waits for the rest).
  for (int waited = 0; waited < kFinishWaitTicks && analysis_.predicting(); ++waited) {
    Task<std::chrono::nanoseconds> tick = wait_for_tick(next_tick_++);
    try {
      co_await tick;
    } catch (const std::exception&) {
      break;  // the pacer failed (a simulator gone): finish() waits on its own
    }
  }
  if (!recorder_failed_) {
    try {
      apply(analysis_.finish());
      recorder_.event({now_s_, EventKind::kStateChange, fmt::format("stopping: {}", result.reason)});
      record_final_state(final_check_, output_off, relays_opened);
      recorder_.flush();
    } catch (const std::exception& e) {
      recorder_failed_ = true;
      recorder_error_ = e.what();
    }
  }
  result.data_complete = !recorder_failed_;
  if (recorder_failed_) {
    if (result.outcome == RunOutcome::kCompleted) {
      result.outcome = RunOutcome::kFailed;
      result.end_kind = EndKind::kStoreError;
    }
    result.reason += fmt::format("; the store failed, data did not all reach it: {}", recorder_error_);
  }
  for (const auto& p : problems) result.reason += "; " + p;
  if (result.left_unsafe) result.reason = fmt::format("UNSAFE STOP: {}; the run had ended: {}", unsafe_note, result.reason);
  switch (result.outcome) {
    case RunOutcome::kCompleted: machine_.transition(RunState::kFinished); break;
    case RunOutcome::kAborted: machine_.transition(RunState::kAborted); break;
    // kUnsafeStop, like kFailed, ends in the failed state.
    default: machine_.transition(RunState::kFailed); break;
  }
  result.state = machine_.state();
}

Task<Runner::StopCheck> Runner::verify_safe(const RunPlan& plan, bool relays_opened, bool judge) {
  const PlausibilitySettings& ps = plan.plausibility;
  const double tick_s = std::chrono::duration<double>(plan.tick).count();
  double residual_sum_a = 0, cycler_sum_a = 0, voltage_v = 0;
  int n = 0;
  std::optional<SampleRow> last;
  try {
    const int readings = judge ? ps.stop_verify_samples : 1;
    for (int i = 0; i <= readings; ++i) {
      Task<std::chrono::nanoseconds> tick = wait_for_tick(next_tick_++);
      co_await tick;
      Task<StandReading> next = read();
      const StandReading r = co_await next;
      if (i == 0) continue;  // the first reading may predate the switch
      residual_sum_a += r.battery_current_a - r.cycler_current_a;
      cycler_sum_a += r.cycler_current_a;
      voltage_v = r.string_voltage_v;
      ++n;
      SampleRow sample;
      sample.time_s = last_sample_s_ + (i + 1) * tick_s;  // after the last sample of the run, a tick apart
      sample.set_current_a = 0;                           // the output is off
      sample.cycler_current_a = r.cycler_current_a;
      sample.battery_current_a = r.battery_current_a;
      sample.string_voltage_v = r.string_voltage_v;
      const std::size_t packs = std::min(r.pack_voltage_v.size(), sample.pack_voltage_v.size());
      std::copy_n(r.pack_voltage_v.begin(), packs, sample.pack_voltage_v.begin());
      sample.relay_closed = !relays_opened && !is_open_circuit(connected_ohm_);
      if (sample.relay_closed) sample.parasitic_resistance_ohm = connected_ohm_;
      last = sample;
    }
  } catch (const std::exception& e) {
    if (!judge) co_return StopCheck{false, fmt::format("the stand could not be read after the stop ({})", e.what()), {}};
    co_return StopCheck{!relays_opened,
            fmt::format("the stand could not be read after the stop ({}), so no current was shown to have stopped{}",
                        e.what(), relays_opened ? "" : " and the relays were not opened: check the resistor bank"), {}};
  }
  if (n == 0) co_return StopCheck{};
  if (!judge) co_return StopCheck{false, {}, last};
  const double residual_a = residual_sum_a / n, cycler_a = cycler_sum_a / n;
  if (!std::isfinite(residual_a) || std::abs(residual_a) > ps.balance_tolerance_a) {
    co_return StopCheck{true, fmt::format("after output off and all relays open the battery current still exceeds the cycler's by "
                              "{:.2f} A (mean of {} readings at {:.2f} V: about {:.2f} ohm across the string); a relay "
                              "is stuck closed or the relay board ignores commands. Disconnect the resistor bank's "
                              "supply before touching the stand",
                              residual_a, n, voltage_v, std::abs(residual_a) > 0 ? voltage_v / std::abs(residual_a) : 0.0), last};
  }
  if (!std::isfinite(cycler_a) || std::abs(cycler_a) > ps.balance_tolerance_a) {
    co_return StopCheck{true, fmt::format("after output off the cycler still carries {:.2f} A (mean of {} readings): its output "
                              "did not go off; stop the channel on the tester",
                              cycler_a, n), last};
  }
  if (!relays_opened) {
    co_return StopCheck{false, fmt::format("the relays did not answer, but no current flows through the string (residual {:.3f} A)",
                               residual_a), last};
  }
  co_return StopCheck{false, {}, last};
}

void Runner::record_final_state(const StopCheck& check, bool output_off, bool relays_opened) {
  const double at_s = check.final_sample ? check.final_sample->time_s : now_s_;
  std::string detail;
  if (check.unsafe) {
    detail = fmt::format("unsafe: {}", check.note);
  } else if (!check.final_sample) {
    detail = fmt::format("stopped, not measured: output {}, relays {}{}", output_off ? "off" : "NOT confirmed off",
                         relays_opened ? "commanded open" : "NOT confirmed open",
                         check.note.empty() ? std::string() : "; " + check.note);
  } else {
    const SampleRow& f = *check.final_sample;
    detail = fmt::format("safe: output {}, relays {}; final sample at {:.1f} s: {:.2f} A through the string, {:.2f} A from "
                         "the cycler, {:.2f} V",
                         output_off ? "off" : "NOT confirmed off (no current measured)",
                         relays_opened ? "open" : "NOT confirmed open (no current measured)", at_s, f.battery_current_a,
                         f.cycler_current_a, f.string_voltage_v);
  }
  recorder_.event({at_s, EventKind::kStateChange, detail});
}

}  // namespace hilstand
