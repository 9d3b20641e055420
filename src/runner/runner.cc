#include "runner/runner.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <limits>

namespace hilstand {
namespace {

// An error from the recorder is kept apart from device errors: it decides
// whether the run's data is complete.
struct RecorderFailure : std::runtime_error {
  using std::runtime_error::runtime_error;
};

// The cycler's own limits sit just outside the software ones: it protects
// the battery when the controller cannot (cycler_limits_for, stand.h, which
// hilstand probe programs too).
CyclerLimits cycler_limits(const RunPlan& plan) { return cycler_limits_for(plan.limits, plan.packs); }

// A waveform run waits this long past the waveform's length for the cycler to end it.
constexpr double kWaveformEndGraceS = 5.0;
// The cycler's test time may stand still this long while it reports the test running.
constexpr double kTestClockStallS = 2.0;

// Awaits one TickCall on a TickIo: suspends only when the TickIo queued it.
struct TickAwaiter {
  TickIo& io;
  TickCall call;
  bool await_ready() const noexcept { return false; }
  bool await_suspend(std::coroutine_handle<> h) {
    call.waiting = h;
    return !io.submit(call);
  }
  TickCall await_resume() {
    if (call.error) std::rethrow_exception(call.error);
    return std::move(call);
  }
};

}  // namespace

void carry_directly(TickCall& call) {
  try {
    if (call.kind == TickCall::Kind::kSetCurrent) {
      call.set_result = call.cycler->set_current(call.current_a);
    } else if (call.kind == TickCall::Kind::kRead) {
      call.reading = call.cycler->read();
    }
  } catch (...) {
    call.error = std::current_exception();
  }
}

bool DirectTickIo::submit(TickCall& call) {
  if (call.kind != TickCall::Kind::kTick) {
    carry_directly(call);
    return true;
  }
  try {
    call.lateness = pacer_.wait_for_tick(call.tick);
  } catch (...) {
    call.error = std::current_exception();
  }
  return true;
}

Task<SetPointResult> Runner::set_current(double current_a) {
  TickCall call;
  call.kind = TickCall::Kind::kSetCurrent;
  call.cycler = &cycler_;
  call.current_a = current_a;
  TickAwaiter awaiter{*io_, std::move(call)};
  const TickCall done = co_await awaiter;
  co_return done.set_result;
}

Task<StandReading> Runner::read() {
  TickCall call;
  call.kind = TickCall::Kind::kRead;
  call.cycler = &cycler_;
  TickAwaiter awaiter{*io_, std::move(call)};
  TickCall done = co_await awaiter;
  co_return std::move(done.reading);
}

Task<std::chrono::nanoseconds> Runner::wait_for_tick(long tick) {
  TickCall call;
  call.kind = TickCall::Kind::kTick;
  call.tick = tick;
  TickAwaiter awaiter{*io_, std::move(call)};
  const TickCall done = co_await awaiter;
  co_return done.lateness;
}

WaveformPlay waveform_play(const RunPlan& plan) {
  WaveformPlay w;
  w.tick_s = std::chrono::duration<double>(plan.tick).count();
  const double t0 = plan.profile.start_s();
  const long n = std::lround((plan.profile.end_s() - t0) / w.tick_s);
  w.current_a.reserve(static_cast<std::size_t>(std::max(n, 0L)));
  for (long k = 0; k < n; ++k) w.current_a.push_back(plan.profile.value_at(t0 + static_cast<double>(k) * w.tick_s));
  const CyclerLimits limits = cycler_limits(plan);
  // The cut-off for the string: each pack's, summed. The runner's per-pack
  // cut-off stays first; this is the cycler's own, should the controller die.
  w.string_end_min_v = static_cast<double>(plan.packs) * plan.limits.pack_min_voltage_v;
  w.string_end_max_v = limits.v_max_v;
  w.string_limit_min_v = limits.v_min_v;
  w.string_limit_max_v = limits.v_max_v;
  w.rows = plan.profile.waveform;
  return w;
}

Runner::Runner(Cycler& cycler, ParasiticLoad& load, LiveAnalysis& analysis, RunRecorder& recorder, Pacer& pacer,
               const std::atomic<bool>& stop_requested)
    : cycler_(cycler),
      load_(load),
      analysis_(analysis),
      recorder_(recorder),
      pacer_(pacer),
      stop_requested_(stop_requested) {}

void Runner::record_event(double time_s, EventKind kind, std::string detail) {
  try {
    recorder_.event({time_s, kind, std::move(detail)});
  } catch (const std::exception& e) {
    throw RecorderFailure(e.what());
  }
}

void Runner::apply(const AnalysisOutput& out) {
  try {
    for (const auto& e : out.estimates) recorder_.estimate(e);
    if (out.parasitic) recorder_.parasitic(*out.parasitic);
    for (const auto& p : out.predictions) recorder_.prediction(p);
    for (const auto& e : out.events) recorder_.event(e);
  } catch (const std::exception& e) {
    throw RecorderFailure(e.what());
  }
}

bool Runner::over_in_window(std::deque<double>& times_s, double time_s, double window_s, int max) {
  times_s.push_back(time_s);
  while (!times_s.empty() && times_s.front() <= time_s - window_s) times_s.pop_front();
  if (static_cast<int>(times_s.size()) > max) return true;
  return false;
}

std::string Runner::implausible(const RunPlan& plan, const StandReading& r, double time_s) {
  // Checked before the reading is used for anything: a negative or absent
  // voltage is never a cut-off, and no limit is judged on a value that cannot be.
  auto finite = [&](double v, const std::string& what) -> std::string {
    return std::isfinite(v) ? std::string() : fmt::format("{} is not a number ({}) at {:.1f} s", what, v, time_s);
  };
  std::string why = finite(r.cycler_current_a, "the cycler current (4,7)");
  if (why.empty()) why = finite(r.string_voltage_v, "the string voltage (4,7)");
  if (why.empty()) why = finite(r.battery_current_a, "the battery current (aux input)");
  for (std::size_t p = 0; why.empty() && p < r.pack_voltage_v.size(); ++p) {
    why = finite(r.pack_voltage_v[p], fmt::format("pack {} voltage (aux input {})", p + 1, p + 1));
  }
  if (!why.empty()) return why;
  for (std::size_t p = 0; p < r.pack_voltage_v.size(); ++p) {
    const double v = r.pack_voltage_v[p];
    if (v < 0 || v > plan.limits.pack_max_voltage_v) {
      return fmt::format("pack {} voltage {:.3f} V (aux input {}) at {:.1f} s is outside 0..{:.2f} V (the pack limit): "
                         "the reading is not believed; check the sense wiring",
                         p + 1, v, p + 1, time_s, plan.limits.pack_max_voltage_v);
    }
  }
  const double string_max_v = static_cast<double>(plan.packs) * plan.limits.pack_max_voltage_v;
  if (r.string_voltage_v < 0 || r.string_voltage_v > string_max_v) {
    return fmt::format("string voltage {:.3f} V (4,7) at {:.1f} s is outside 0..{:.2f} V: the reading is not believed",
                       r.string_voltage_v, time_s, string_max_v);
  }
  const double charge_limit_a = plan.limits.max_charge_current_a + plan.plausibility.charge_tolerance_a;
  if (r.battery_current_a < -charge_limit_a || r.cycler_current_a < -charge_limit_a) {
    const bool battery = r.battery_current_a < -charge_limit_a;
    return fmt::format("charge current {:.2f} A ({}) at {:.1f} s: the experiment allows {:.1f} A of charge; is another "
                       "client driving the channel?",
                       battery ? -r.battery_current_a : -r.cycler_current_a,
                       battery ? "battery current, aux input" : "cycler current (4,7)", time_s,
                       plan.limits.max_charge_current_a);
  }
  return {};
}

double Runner::scheduled_resistance(const RunPlan& plan, double time_s) const {
  // The last step that has started and not ended wins; none: all open.
  double r = kOpenCircuitOhm;
  for (const auto& step : plan.parasitic) {
    if (time_s + 1e-9 >= step.at_s && (!step.until_s || time_s + 1e-9 < *step.until_s)) r = step.resistance_ohm;
  }
  return r;
}

std::string Runner::prepare(const RunPlan& plan) {
  const StandInfo info = cycler_.identify();
  const int aux_needed = static_cast<int>(plan.packs) + 1;  // each pack's voltage and the battery current
  if (info.aux_channels < aux_needed) {
    throw DeviceError("cycler", fmt::format("the stand has {} auxiliary inputs; the experiment needs {} ({} pack "
                                            "voltages and the battery current)",
                                            info.aux_channels, aux_needed, plan.packs));
  }
  load_.open_all();
  connected_ohm_ = kOpenCircuitOhm;
  const CyclerLimits limits = cycler_limits(plan);
  cycler_.program_limits(limits);
  const std::string protection =
      plan.waveform && !plan.procedure
          ? fmt::format("the waveform's every row ends the test at {:.2f} V on the string, on the cycler alone",
                        static_cast<double>(plan.packs) * plan.limits.pack_min_voltage_v)
          : fmt::format("the cycler's direct-mode watchdog is expected at {:.1f} s (MacNetDirectModeWD, set on the "
                        "tester)",
                        std::chrono::duration<double>(plan.limits.watchdog).count());
  record_event(0, EventKind::kStateChange,
               fmt::format("prepared: stand {}, {} channels, {} aux inputs; all relays open; cycler limits programmed "
                           "(VSafeMin {:.2f} V, VSafeMax {:.2f} V, ISafeDis {:.1f} A); {}",
                           info.system_id, info.test_channels, info.aux_channels, limits.v_min_v, limits.v_max_v,
                           limits.i_max_discharge_a, protection));
  return info.system_id;
}

void Runner::record_steps() {
  if (!program_) return;
  for (std::size_t index : program_->take_begun()) {
    const ProcedureStep& st = plan_->procedure->steps[index];
    std::string until;
    for (const auto& c : st.until) until += (until.empty() ? " until " : " or ") + describe(c);
    record_event(last_sample_s_, EventKind::kStep,  // it began at that reading (0 for the first)
                 fmt::format("step {} '{}' ({}){}", program_->steps_played(), st.name, to_string(st.kind), until));
  }
  for (const StepRow& row : program_->take_ended()) {
    try {
      recorder_.step(row);
    } catch (const std::exception& e) {
      throw RecorderFailure(e.what());
    }
  }
}

Task<> Runner::loop(const RunPlan& plan, RunResult& result) {
  const double tick_s = std::chrono::duration<double>(plan.tick).count();
  const bool procedure = plan.procedure.has_value();
  const bool waveform = plan.waveform && !procedure;
  const double t0 = procedure ? 0.0 : plan.profile.start_s();
  if (procedure) {
    program_.emplace(*plan.procedure, plan.packs, static_cast<double>(plan.packs) * plan.limits.pack_max_voltage_v);
  }
  // A procedure ends with its last step; its bound (every step has one) only
  // sizes the loop and the progress line.
  const double total_s = procedure ? program_->bound_s() : plan.profile.end_s() - t0;
  // (Each step ends on the first reading at or past its condition, up to a tick late.)
  // A waveform ends on the cycler's clock, which may run behind ours: a grace to see it end.
  const long ticks = procedure  ? static_cast<long>(std::ceil(total_s / tick_s) + plan.procedure->steps.size()) + 1
                     : waveform ? std::lround((total_s + kWaveformEndGraceS) / tick_s)
                                : std::lround(total_s / tick_s);
  double last_string_v = std::numeric_limits<double>::quiet_NaN();
  auto setpoint_at = [&](double time_s) {
    if (!procedure) return plan.profile.value_at(t0 + time_s);
    // The procedure's set point, never beyond the experiment's limits (a power
    // step's current grows as the voltage falls).
    return std::clamp(program_->setpoint_a(time_s, last_string_v), -plan.limits.max_charge_current_a,
                      plan.limits.max_discharge_current_a);
  };
  double setpoint_a = setpoint_at(0.0);
  energised_ = true;
  if (waveform) {
    const WaveformStarted w = cycler_.start_waveform(waveform_play(plan));
    record_event(0, EventKind::kStateChange,
                 fmt::format("running: waveform {} ({} rows, {:.1f} s; {}) played by the cycler on its own clock, "
                             "from {:.3f} A",
                             w.name, w.rows, w.duration_s, w.delivery, setpoint_a));
  } else {
    cycler_.start_direct(setpoint_a);
    record_event(0, EventKind::kStateChange, fmt::format("running: direct mode at {:.3f} A", setpoint_a));
  }
  if (!procedure && !plan.profile.waveform.empty()) {
    record_event(0, EventKind::kInfo,
                 waveform ? fmt::format("profile {}: its {} rows played by the cycler as written", plan.profile.path,
                                        plan.profile.waveform.size())
                          : fmt::format("profile {}: {}", plan.profile.path, plan.profile.waveform_conversion));
  }
  accepted_setpoint_a_ = setpoint_a;
  record_steps();
  const PlausibilitySettings& ps = plan.plausibility;
  const double window_s = std::chrono::duration<double>(ps.window).count();
  auto fail = [&](double time_s, std::string why) {
    result.outcome = RunOutcome::kFailed;
    result.reason = std::move(why);
    record_event(time_s, EventKind::kError, result.reason);
  };

  double test_time_s = 0;  // a waveform run's clock: the cycler's test time at the last reading
  int stalled_ticks = 0;    // readings in a row in which that clock did not move
  for (long k = 0; k < ticks; ++k) {
    now_s_ = waveform ? test_time_s : static_cast<double>(k) * tick_s;
    if (stop_requested_.load() || (run_stop_ && run_stop_->load())) {
      result.outcome = RunOutcome::kAborted;
      result.reason = fmt::format("operator stop at {:.1f} s", now_s_);
      co_return;
    }
    try {
      const double wanted_ohm = scheduled_resistance(plan, now_s_);
      if (wanted_ohm != connected_ohm_) {
        if (is_open_circuit(wanted_ohm)) {
          load_.open_all();
        } else {
          energised_ = true;
          load_.connect(wanted_ohm);
        }
        balance_misses_ = 0;
        record_event(now_s_, EventKind::kRelaySwitch,
                     is_open_circuit(wanted_ohm) ? std::string("all open") : fmt::format("{:g} ohm connected", wanted_ohm));
        connected_ohm_ = wanted_ohm;
      }
      setpoint_a = setpoint_at(now_s_);
      if (k > 0 && !waveform) {
        Task<SetPointResult> set = set_current(setpoint_a);
        const SetPointResult taken = co_await set;
        switch (taken) {
          case SetPointResult::kOk: accepted_setpoint_a_ = setpoint_a; break;
          case SetPointResult::kTooFast:
            ++result.throttle_rejections;
            record_event(now_s_, EventKind::kThrottleRejection, fmt::format("set point {:.3f} A refused (Result 3)", setpoint_a));
            if (over_in_window(throttle_times_s_, now_s_, window_s, ps.max_throttle_rejections)) {
              co_return fail(now_s_, fmt::format("throttle storm: more than {} set points refused (Result 3) within {:g} s "
                                              "at {:.1f} s; the profile is no longer the one planned",
                                              ps.max_throttle_rejections, window_s, now_s_));
            }
            break;
          case SetPointResult::kRejected:
            throw DeviceError("cycler", fmt::format("set point {:.3f} A rejected", setpoint_a));
        }
      }
      load_.keep_alive();
      Task<std::chrono::nanoseconds> tick = wait_for_tick(k + 1);
      const auto lateness = co_await tick;
      next_tick_ = k + 2;
      if (pacer_.real_time()) {
        result.tick_lateness_ms.push_back(std::chrono::duration<double, std::milli>(lateness).count());
        if (lateness > ps.late_tick && over_in_window(late_times_s_, now_s_, window_s, ps.max_late_ticks)) {
          co_return fail(now_s_, fmt::format("the stand's replies are too slow to hold 10 Hz: more than {} ticks over {} ms "
                                          "late within {:g} s at {:.1f} s (the last {:.0f} ms late)",
                                          ps.max_late_ticks, ps.late_tick.count(), window_s, now_s_,
                                          std::chrono::duration<double, std::milli>(lateness).count()));
        }
      }
      Task<StandReading> next = read();
      const StandReading reading = co_await next;
      ++result.ticks;
      if (waveform) {
        // The cycler's clock is the run's: believed only while it moves forward.
        if (!std::isfinite(reading.test_time_s) || reading.test_time_s + 1e-6 < test_time_s) {
          co_return fail(test_time_s, fmt::format("the cycler's test time went from {:.2f} s to {} s: the test playing "
                                               "is not the one started (reset or restarted on the tester?)",
                                               test_time_s, reading.test_time_s));
        }
        const bool moved = reading.test_time_s > test_time_s + 1e-9;
        stalled_ticks = moved || reading.status != ChannelStatus::kRunning ? 0 : stalled_ticks + 1;
        if (static_cast<double>(stalled_ticks) * tick_s >= kTestClockStallS) {
          co_return fail(test_time_s, fmt::format("the cycler's test time stood at {:.2f} s for {} readings while the "
                                               "channel reported its test running: its clock or its replies are stuck",
                                               test_time_s, stalled_ticks));
        }
        // A reading at the same test time as the last carries nothing new (and a
        // zero time step is nothing to estimate over): not recorded again.
        if (!moved && reading.status == ChannelStatus::kRunning) continue;
        test_time_s = reading.test_time_s;
        // The row in force over the interval the reading closes (half a tick back).
        setpoint_a = plan.profile.value_at(t0 + std::max(0.0, test_time_s - 0.5 * tick_s));
        accepted_setpoint_a_ = setpoint_a;
      }
      SampleRow sample;
      sample.time_s = waveform ? test_time_s : static_cast<double>(k + 1) * tick_s;
      sample.set_current_a = setpoint_a;
      sample.cycler_current_a = reading.cycler_current_a;
      sample.battery_current_a = reading.battery_current_a;
      sample.string_voltage_v = reading.string_voltage_v;
      const std::size_t packs = std::min(reading.pack_voltage_v.size(), sample.pack_voltage_v.size());
      std::copy_n(reading.pack_voltage_v.begin(), packs, sample.pack_voltage_v.begin());
      sample.relay_closed = !is_open_circuit(connected_ohm_);
      if (sample.relay_closed) sample.parasitic_resistance_ohm = connected_ohm_;
      last_sample_s_ = sample.time_s;
      try {
        recorder_.sample(sample);
      } catch (const std::exception& e) {
        throw RecorderFailure(e.what());
      }
      if (std::string why = implausible(plan, reading, sample.time_s); !why.empty()) co_return fail(sample.time_s, why);
      apply(analysis_.on_sample(sample));

      if (waveform && reading.status == ChannelStatus::kEndedNormally) {
        const bool whole = sample.time_s >= total_s - tick_s - 1e-6;
        result.outcome = whole ? RunOutcome::kCompleted : RunOutcome::kFailed;
        result.reason = whole ? fmt::format("waveform played to its end ({:.1f} s on the cycler's clock)", sample.time_s)
                              : fmt::format("the cycler ended the waveform at {:.1f} s of {:.1f} s ({})", sample.time_s,
                                            total_s, reading.status_detail);
        if (!whole) record_event(sample.time_s, EventKind::kError, result.reason);
        co_return;
      }
      if (reading.status != ChannelStatus::kRunning) {
        const bool voltage = reading.status == ChannelStatus::kEndedAtVoltageLimit;
        result.outcome = voltage ? RunOutcome::kCompleted : RunOutcome::kFailed;
        result.reached_cutoff = voltage;
        result.reason = fmt::format("the cycler ended the test at {:.1f} s ({}{})", sample.time_s,
                                    reading.status_detail, voltage ? ": voltage limit" : "");
        record_event(sample.time_s, voltage ? EventKind::kCutoff : EventKind::kError, result.reason);
        co_return;
      }
      for (std::size_t p = 0; p < reading.pack_voltage_v.size(); ++p) {
        if (reading.pack_voltage_v[p] <= plan.limits.pack_min_voltage_v) {
          result.outcome = RunOutcome::kCompleted;
          result.reached_cutoff = true;
          result.reason = fmt::format("pack {} reached {:.3f} V (cut-off {:.2f} V) at {:.1f} s", p + 1,
                                      reading.pack_voltage_v[p], plan.limits.pack_min_voltage_v, sample.time_s);
          record_event(sample.time_s, EventKind::kCutoff, result.reason);
          co_return;
        }
      }
      if (reading.battery_current_a > plan.limits.max_discharge_current_a) {
        result.outcome = RunOutcome::kFailed;
        result.reason = fmt::format("battery current {:.2f} A above the {:.1f} A limit at {:.1f} s",
                                    reading.battery_current_a, plan.limits.max_discharge_current_a, sample.time_s);
        record_event(sample.time_s, EventKind::kError, result.reason);
        co_return;
      }
      // The relays, by current balance (the board answers nothing): the residual
      // must be what the connected resistance draws, V / R, or 0 when all is open.
      const double residual_a = reading.battery_current_a - reading.cycler_current_a;
      const double expected_a = is_open_circuit(connected_ohm_) ? 0.0 : reading.string_voltage_v / connected_ohm_;
      const double balance_tol_a = ps.balance_tolerance_a + ps.balance_tolerance_fraction * std::abs(expected_a);
      balance_misses_ = std::abs(residual_a - expected_a) > balance_tol_a ? balance_misses_ + 1 : 0;
      if (balance_misses_ >= ps.balance_debounce_samples) {
        co_return fail(sample.time_s,
                    fmt::format("current balance off at {:.1f} s: battery minus cycler current is {:.2f} A for {} "
                                "readings, expected {:.2f} A ({}); {}",
                                sample.time_s, residual_a, balance_misses_, expected_a,
                                !is_open_circuit(connected_ohm_) ? fmt::format("{:g} ohm connected at {:.2f} V", connected_ohm_,
                                                                  reading.string_voltage_v)
                                                    : std::string("all relays open"),
                                residual_a > expected_a ? "a resistor we did not connect is across the string (a relay "
                                                          "stuck closed, or another client closed it)"
                                                        : "the resistor we connected draws no current (a relay stuck "
                                                          "open, or the board ignores commands)"));
      }
      // The cycler, against the set point it took.
      const double sp_tol_a = ps.setpoint_tolerance_a + ps.setpoint_tolerance_fraction * std::abs(accepted_setpoint_a_);
      const double sp_error_a = std::abs(reading.cycler_current_a - accepted_setpoint_a_);
      setpoint_misses_ = sp_error_a > sp_tol_a ? setpoint_misses_ + 1 : 0;
      if (sp_error_a > ps.setpoint_outlier_factor * sp_tol_a &&
          over_in_window(outlier_times_s_, sample.time_s, window_s, ps.max_setpoint_outliers)) {
        co_return fail(sample.time_s,
                    fmt::format("the cycler current does not follow its set point: more than {} readings off it by over "
                                "{:.2f} A within {:g} s, the last {:.2f} A measured (4,7) at {:.1f} s with {:.2f} A set; "
                                "is another client driving the channel?",
                                ps.max_setpoint_outliers, ps.setpoint_outlier_factor * sp_tol_a, window_s,
                                reading.cycler_current_a, sample.time_s, accepted_setpoint_a_));
      }
      if (setpoint_misses_ >= ps.setpoint_debounce_samples) {
        co_return fail(sample.time_s,
                    fmt::format("the cycler current does not follow its set point: {:.2f} A measured (4,7), {:.2f} A "
                                "set, for {} readings to {:.1f} s (tolerance {:.2f} A); is another client driving the "
                                "channel?",
                                reading.cycler_current_a, accepted_setpoint_a_, setpoint_misses_, sample.time_s,
                                sp_tol_a));
      }
      if (program_) {
        last_string_v = reading.string_voltage_v;
        program_->observe(sample);
        record_steps();
        if (program_->done()) {
          result.outcome = RunOutcome::kCompleted;
          result.reason = fmt::format("procedure done: {} step(s) in {:.1f} s", program_->steps_played(), sample.time_s);
          co_return;
        }
      }
      if (progress_ && (k + 1) % 10 == 0) {
        std::string step;
        if (program_ && program_->current()) {
          step = fmt::format("step {} '{}'", program_->steps_played(), program_->current()->name);
        }
        progress_({sample.time_s, total_s, reading.pack_voltage_v, analysis_.status_line(), std::move(step)});
      }
    } catch (const DeviceError& e) {
      if (!e.link_lost() || result.reconnects >= plan.max_reconnects) throw;
      record_event(now_s_, EventKind::kError, e.what());
      load_.open_all();  // relays fail open while the link is down
      connected_ohm_ = kOpenCircuitOhm;
      if (!cycler_.reconnect()) throw;
      ++result.reconnects;
      balance_misses_ = setpoint_misses_ = 0;
      if (waveform) {
        const WaveformStarted w = cycler_.start_waveform(waveform_play(plan));
        record_event(now_s_, EventKind::kReconnect,
                     fmt::format("link re-established (reconnect {} of at most {}): waveform {}: {}", result.reconnects,
                                 plan.max_reconnects, w.name, w.delivery));
        continue;
      }
      const DirectStart found = cycler_.start_direct(setpoint_a);
      accepted_setpoint_a_ = setpoint_a;
      record_event(now_s_, EventKind::kReconnect,
                   fmt::format("link re-established (reconnect {} of at most {}): {}; resumed at {:.3f} A",
                               result.reconnects, plan.max_reconnects, describe(found), setpoint_a));
    }
  }
  if (program_) {
    // Cannot happen while every step is bounded; said plainly if it does.
    co_return fail(now_s_, fmt::format("the procedure did not end within its bound of {:.1f} s", total_s));
  }
  if (waveform) {
    co_return fail(now_s_, fmt::format("the cycler had not ended the {:.1f} s waveform within {:.1f} s of the "
                                    "controller's clock (its own test time is {:.1f} s): its clock runs slow, or the "
                                    "test is stuck",
                                    total_s, total_s + kWaveformEndGraceS, test_time_s));
  }
  result.outcome = RunOutcome::kCompleted;
  result.reason = fmt::format("profile done ({:.1f} s)", total_s);
}

RunResult Runner::run(const RunPlan& plan) {
  DirectTickIo io(pacer_);
  return run_to_end(run_async(plan, io));
}

Task<RunResult> Runner::run_async(const RunPlan& plan, TickIo& io) {
  RunResult result;
  plan_ = &plan;
  io_ = &io;
  machine_.transition(RunState::kPreparing);
  try {
    result.cycler_serial = prepare(plan);
    machine_.transition(RunState::kRunning);
    started_ = true;
    Task<> body = loop(plan, result);
    co_await body;
  } catch (const RecorderFailure& e) {
    recorder_failed_ = true;
    recorder_error_ = e.what();
    result.outcome = RunOutcome::kFailed;
    result.reason = fmt::format("store error at {:.1f} s", now_s_);
  } catch (const DeviceError& e) {
    result.outcome = RunOutcome::kFailed;
    result.reason = fmt::format("device error at {:.1f} s: {}", now_s_, e.what());
  } catch (const std::exception& e) {
    result.outcome = RunOutcome::kFailed;
    result.reason = fmt::format("error at {:.1f} s: {}", now_s_, e.what());
  }
  Task<> stop = stop_safely(result);
  co_await stop;
  program_.reset();
  plan_ = nullptr;
  io_ = nullptr;
  co_return result;
}

}  // namespace hilstand
