#include "runner/runner.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <memory>

#include "runner/reading_check.h"
#include "runner/set_point_source.h"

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

Runner::~Runner() = default;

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

void Runner::record_source() {
  for (EventRow& e : source_->take_events()) record_event(e.time_s, e.kind, std::move(e.detail));
  for (const StepRow& row : source_->take_steps()) {
    try {
      recorder_.step(row);
    } catch (const std::exception& e) {
      throw RecorderFailure(e.what());
    }
  }
}

void Runner::fail(RunResult& result, double time_s, EndKind kind, std::string why) {
  result.outcome = RunOutcome::kFailed;
  result.end_kind = kind;
  result.reason = std::move(why);
  record_event(time_s, EventKind::kError, result.reason);
}

void Runner::start_playing(const RunPlan& plan, const SetPointSource& source, double setpoint_a) {
  energised_ = true;
  if (plan.cycler_procedure) {
    const WaveformStarted p = cycler_.start_procedure(plan.cycler_procedure->delivery);
    record_event(0, EventKind::kStateChange,
                 fmt::format("running: procedure {} ({} steps; {}) run by the cycler on its own clock, followed "
                             "step by step (about {:.0f} s on the battery model)",
                             p.name, plan.cycler_procedure->file->steps.size(), p.delivery,
                             plan.cycler_procedure->expected_s));
  } else if (source.cycler_plays()) {
    const WaveformStarted w = cycler_.start_waveform(waveform_play(plan));
    record_event(0, EventKind::kStateChange,
                 fmt::format("running: waveform {} ({} rows, {:.1f} s; {}) played by the cycler on its own clock, "
                             "from {:.3f} A",
                             w.name, w.rows, w.duration_s, w.delivery, setpoint_a));
  } else {
    cycler_.start_direct(setpoint_a);
    record_event(0, EventKind::kStateChange, fmt::format("running: direct mode at {:.3f} A", setpoint_a));
  }
  if (!plan.procedure && !plan.profile.waveform.empty()) {
    record_event(0, EventKind::kInfo,
                 source.cycler_plays() ? fmt::format("profile {}: its {} rows played by the cycler as written",
                                                     plan.profile.path, plan.profile.waveform.size())
                                       : fmt::format("profile {}: {}", plan.profile.path, plan.profile.waveform_conversion));
  }
  accepted_setpoint_a_ = setpoint_a;
}

void Runner::switch_relays(const RunPlan& plan, ReadingCheck& check) {
  const double wanted_ohm = scheduled_resistance(plan, now_s_);
  if (wanted_ohm == connected_ohm_) return;
  if (is_open_circuit(wanted_ohm)) {
    load_.open_all();
  } else {
    energised_ = true;
    load_.connect(wanted_ohm);
  }
  check.relays_switched();
  record_event(now_s_, EventKind::kRelaySwitch,
               is_open_circuit(wanted_ohm) ? std::string("all open") : fmt::format("{:g} ohm connected", wanted_ohm));
  connected_ohm_ = wanted_ohm;
}

std::string Runner::take_answer(const RunPlan& plan, SetPointResult taken, double setpoint_a, RunResult& result) {
  const PlausibilitySettings& ps = plan.plausibility;
  const double window_s = std::chrono::duration<double>(ps.window).count();
  switch (taken) {
    case SetPointResult::kOk: accepted_setpoint_a_ = setpoint_a; break;
    case SetPointResult::kTooFast:
      ++result.throttle_rejections;
      record_event(now_s_, EventKind::kThrottleRejection, fmt::format("set point {:.3f} A refused (Result 3)", setpoint_a));
      if (over_in_window(throttle_times_s_, now_s_, window_s, ps.max_throttle_rejections)) {
        return fmt::format("throttle storm: more than {} set points refused (Result 3) within {:g} s "
                           "at {:.1f} s; the profile is no longer the one planned",
                           ps.max_throttle_rejections, window_s, now_s_);
      }
      break;
    case SetPointResult::kRejected:
      throw DeviceError("cycler", fmt::format("set point {:.3f} A rejected", setpoint_a));
  }
  return {};
}

std::string Runner::note_lateness(const RunPlan& plan, std::chrono::nanoseconds lateness, RunResult& result) {
  if (!pacer_.real_time()) return {};
  const PlausibilitySettings& ps = plan.plausibility;
  const double window_s = std::chrono::duration<double>(ps.window).count();
  result.tick_lateness_ms.push_back(std::chrono::duration<double, std::milli>(lateness).count());
  if (lateness > ps.late_tick && over_in_window(late_times_s_, now_s_, window_s, ps.max_late_ticks)) {
    return fmt::format("the stand's replies are too slow to hold 10 Hz: more than {} ticks over {} ms "
                       "late within {:g} s at {:.1f} s (the last {:.0f} ms late)",
                       ps.max_late_ticks, ps.late_tick.count(), window_s, now_s_,
                       std::chrono::duration<double, std::milli>(lateness).count());
  }
  return {};
}

SampleRow Runner::record_sample(const StandReading& reading, double time_s, double setpoint_a) {
  SampleRow sample;
  sample.time_s = time_s;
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
  return sample;
}

bool Runner::ended_by_cycler(const StandReading& reading, double time_s, const SetPointSource& source,
                             RunResult& result) {
  if (source.cycler_plays() && reading.status == ChannelStatus::kEndedNormally) {
    const SourceEnd end = source.cycler_ended(time_s, reading.status_detail);
    result.outcome = end.completed ? RunOutcome::kCompleted : RunOutcome::kFailed;
    result.end_kind = end.completed ? EndKind::kPlannedEnd : EndKind::kCyclerEnded;
    result.reason = end.reason;
    if (!end.completed) record_event(time_s, EventKind::kError, result.reason);
    return true;
  }
  if (reading.status != ChannelStatus::kRunning) {
    const bool voltage = reading.status == ChannelStatus::kEndedAtVoltageLimit;
    result.outcome = voltage ? RunOutcome::kCompleted : RunOutcome::kFailed;
    result.end_kind = voltage ? EndKind::kCutoff : EndKind::kCyclerEnded;
    result.reached_cutoff = voltage;
    result.reason = fmt::format("the cycler ended the test at {:.1f} s ({}{})", time_s, reading.status_detail,
                                voltage ? ": voltage limit" : "");
    record_event(time_s, voltage ? EventKind::kCutoff : EventKind::kError, result.reason);
    return true;
  }
  return false;
}

void Runner::end_on(const ReadingVerdict& verdict, double time_s, RunResult& result) {
  if (verdict.kind != ReadingVerdict::Kind::kCutoff) return fail(result, time_s, EndKind::kCrossCheck, verdict.reason);
  result.outcome = RunOutcome::kCompleted;
  result.end_kind = EndKind::kCutoff;
  result.reached_cutoff = true;
  result.reason = verdict.reason;
  record_event(time_s, EventKind::kCutoff, result.reason);
}

bool Runner::resume_after(const DeviceError& e, const RunPlan& plan, const SetPointSource& source, double setpoint_a,
                          ReadingCheck& check, RunResult& result) {
  if (!e.link_lost() || result.reconnects >= plan.max_reconnects) return false;
  record_event(now_s_, EventKind::kError, e.what());
  load_.open_all();  // relays fail open while the link is down
  connected_ohm_ = kOpenCircuitOhm;
  if (!cycler_.reconnect()) return false;
  ++result.reconnects;
  check.link_restored();
  if (plan.cycler_procedure) {
    const WaveformStarted p = cycler_.start_procedure(plan.cycler_procedure->delivery);
    record_event(now_s_, EventKind::kReconnect,
                 fmt::format("link re-established (reconnect {} of at most {}): procedure {}: {}", result.reconnects,
                             plan.max_reconnects, p.name, p.delivery));
    return true;
  }
  if (source.cycler_plays()) {
    const WaveformStarted w = cycler_.start_waveform(waveform_play(plan));
    record_event(now_s_, EventKind::kReconnect,
                 fmt::format("link re-established (reconnect {} of at most {}): waveform {}: {}", result.reconnects,
                             plan.max_reconnects, w.name, w.delivery));
    return true;
  }
  const DirectStart found = cycler_.start_direct(setpoint_a);
  accepted_setpoint_a_ = setpoint_a;
  record_event(now_s_, EventKind::kReconnect,
               fmt::format("link re-established (reconnect {} of at most {}): {}; resumed at {:.3f} A",
                           result.reconnects, plan.max_reconnects, describe(found), setpoint_a));
  return true;
}

Task<> Runner::loop(const RunPlan& plan, RunResult& result) {
  if (plan.procedure) {
    program_.emplace(*plan.procedure, plan.packs, static_cast<double>(plan.packs) * plan.limits.pack_max_voltage_v);
  }
  source_ = make_set_point_source(plan, program_ ? &*program_ : nullptr);
  SetPointSource* const source = source_.get();
  double setpoint_a = source->next_set_point(0.0);
  start_playing(plan, *source, setpoint_a);
  record_source();
  ReadingCheck check(plan);

  for (long k = 0; k < source->ticks(); ++k) {
    now_s_ = source->tick_start_s(k);
    if (stop_requested_.load() || (run_stop_ && run_stop_->load())) {
      result.outcome = RunOutcome::kAborted;
      result.end_kind = EndKind::kOperatorStop;
      result.reason = fmt::format("operator stop at {:.1f} s", now_s_);
      co_return;
    }
    try {
      switch_relays(plan, check);
      setpoint_a = source->next_set_point(now_s_);
      if (k > 0 && !source->cycler_plays()) {
        Task<SetPointResult> set = set_current(setpoint_a);
        const SetPointResult taken = co_await set;
        if (std::string why = take_answer(plan, taken, setpoint_a, result); !why.empty()) {
          co_return fail(result, now_s_, EndKind::kCyclerRefused, std::move(why));
        }
      }
      load_.keep_alive();
      Task<std::chrono::nanoseconds> tick = wait_for_tick(k + 1);
      const auto lateness = co_await tick;
      next_tick_ = k + 2;
      if (std::string why = note_lateness(plan, lateness, result); !why.empty()) {
        co_return fail(result, now_s_, EndKind::kLateTick, std::move(why));
      }
      Task<StandReading> next = read();
      const StandReading reading = co_await next;
      ++result.ticks;
      const ReadingTime at = source->clock(reading, k);
      if (at.kind == ReadingTime::Kind::kClockFault) {
        co_return fail(result, at.time_s, EndKind::kClockFault, at.reason);
      }
      if (at.kind == ReadingTime::Kind::kNothingNew) continue;
      if (at.set_point_a) {
        setpoint_a = *at.set_point_a;
        accepted_setpoint_a_ = setpoint_a;
      }
      const SampleRow sample = record_sample(reading, at.time_s, setpoint_a);
      if (const ReadingVerdict v = check.plausible(reading, sample.time_s); !v.ok()) {
        co_return fail(result, sample.time_s, EndKind::kImplausibleReading, v.reason);
      }
      apply(analysis_.on_sample(sample));

      if (ended_by_cycler(reading, sample.time_s, *source, result)) co_return;
      if (const ReadingVerdict v = check.against_plan(reading, sample.time_s, {connected_ohm_, accepted_setpoint_a_});
          !v.ok()) {
        co_return end_on(v, sample.time_s, result);
      }
      source->observe(sample, reading);
      record_source();
      if (std::string why = source->must_stop(); !why.empty()) {
        co_return fail(result, sample.time_s, EndKind::kCrossCheck, std::move(why));
      }
      if (std::string done = source->done(sample.time_s); !done.empty()) {
        result.outcome = RunOutcome::kCompleted;
        result.end_kind = EndKind::kPlannedEnd;
        result.reason = std::move(done);
        co_return;
      }
      if (progress_ && (k + 1) % 10 == 0) {
        std::string step = source->progress_step();
        progress_({sample.time_s, source->total_s(), reading.pack_voltage_v, analysis_.status_line(), std::move(step)});
      }
    } catch (const DeviceError& e) {
      if (!resume_after(e, plan, *source, setpoint_a, check, result)) throw;
    }
  }
  const SourceEnd end = source->after_last_tick();
  // Not ended in time: the cycler's clock (a waveform it plays) or the procedure's bound.
  if (!end.completed) {
    co_return fail(result, now_s_, source->cycler_plays() ? EndKind::kClockFault : EndKind::kError, end.reason);
  }
  result.outcome = RunOutcome::kCompleted;
  result.end_kind = EndKind::kPlannedEnd;
  result.reason = end.reason;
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
    result.end_kind = EndKind::kStoreError;
    result.reason = fmt::format("store error at {:.1f} s", now_s_);
  } catch (const DeviceError& e) {
    result.outcome = RunOutcome::kFailed;
    result.end_kind = EndKind::kDeviceError;
    result.reason = fmt::format("device error at {:.1f} s: {}", now_s_, e.what());
  } catch (const std::exception& e) {
    result.outcome = RunOutcome::kFailed;
    result.end_kind = EndKind::kError;
    result.reason = fmt::format("error at {:.1f} s: {}", now_s_, e.what());
  }
  Task<> stop = stop_safely(result);
  co_await stop;
  source_.reset();
  program_.reset();
  plan_ = nullptr;
  io_ = nullptr;
  co_return result;
}

}  // namespace hilstand
