#include "runner/runner.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <exception>

namespace hilstand {
namespace {

constexpr int kStatActive = 2;
// RF2 end codes that mean the cycler's own voltage limits ended the test.
bool is_voltage_end(int rf2) { return rf2 == 133 || rf2 == 157 || rf2 == 197 || rf2 == 253; }

// An error from the recorder is kept apart from device errors: it decides
// whether the run's data is complete.
struct RecorderFailure : std::runtime_error {
  using std::runtime_error::runtime_error;
};

}  // namespace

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

double Runner::scheduled_resistance(const RunPlan& plan, double time_s) const {
  // The last step that has started and not ended wins; 0 means all open.
  double r = 0;
  for (const auto& step : plan.parasitic) {
    if (time_s + 1e-9 >= step.at_s && (!step.until_s || time_s + 1e-9 < *step.until_s)) r = step.resistance_ohm;
  }
  return r;
}

void Runner::prepare(const RunPlan& plan) {
  const StandInfo info = cycler_.identify();
  const int aux_needed = static_cast<int>(plan.packs) + 1;  // each pack's voltage and the battery current
  if (info.aux_channels < aux_needed) {
    throw DeviceError("cycler", fmt::format("the stand has {} auxiliary inputs; the experiment needs {} ({} pack "
                                            "voltages and the battery current)",
                                            info.aux_channels, aux_needed, plan.packs));
  }
  load_.open_all();
  connected_ohm_ = 0;
  // The cycler's own limits sit just outside the software ones: it protects
  // the battery when the controller cannot.
  CyclerLimits limits;
  limits.v_min_v = static_cast<double>(plan.packs) * (plan.limits.pack_min_voltage_v - 0.5);
  limits.v_max_v = static_cast<double>(plan.packs) * plan.limits.pack_max_voltage_v;
  limits.i_max_discharge_a = plan.limits.max_discharge_current_a * 1.05;
  limits.i_max_charge_a = std::max(plan.limits.max_charge_current_a, 0.1);
  cycler_.program_limits(limits);
  record_event(0, EventKind::kStateChange,
               fmt::format("prepared: stand {}, {} channels, {} aux inputs; all relays open; cycler limits programmed "
                           "(VSafeMin {:.2f} V, VSafeMax {:.2f} V, ISafeDis {:.1f} A); the cycler's direct-mode watchdog "
                           "is expected at {:.1f} s (MacNetDirectModeWD, set on the tester)",
                           info.system_id, info.test_channels, info.aux_channels, limits.v_min_v, limits.v_max_v,
                           limits.i_max_discharge_a, std::chrono::duration<double>(plan.limits.watchdog).count()));
}

void Runner::loop(const RunPlan& plan, RunResult& result) {
  const double tick_s = std::chrono::duration<double>(plan.tick).count();
  const double t0 = plan.profile.start_s();
  const double total_s = plan.profile.end_s() - t0;
  const long ticks = std::lround(total_s / tick_s);
  double setpoint_a = plan.profile.value_at(t0);
  cycler_.start_direct(setpoint_a);
  record_event(0, EventKind::kStateChange, fmt::format("running: direct mode at {:.3f} A", setpoint_a));

  for (long k = 0; k < ticks; ++k) {
    now_s_ = static_cast<double>(k) * tick_s;
    if (stop_requested_.load()) {
      result.outcome = RunOutcome::kAborted;
      result.reason = fmt::format("operator stop at {:.1f} s", now_s_);
      return;
    }
    try {
      const double wanted_ohm = scheduled_resistance(plan, now_s_);
      if (wanted_ohm != connected_ohm_) {
        if (wanted_ohm == 0) {
          load_.open_all();
        } else {
          load_.connect(wanted_ohm);
        }
        record_event(now_s_, EventKind::kRelaySwitch,
                     wanted_ohm == 0 ? std::string("all open") : fmt::format("{:g} ohm connected", wanted_ohm));
        connected_ohm_ = wanted_ohm;
      }
      setpoint_a = plan.profile.value_at(t0 + now_s_);
      if (k > 0) {
        switch (cycler_.set_current(setpoint_a)) {
          case SetPointResult::kOk: break;
          case SetPointResult::kTooFast:
            ++result.throttle_rejections;
            record_event(now_s_, EventKind::kThrottleRejection, fmt::format("set point {:.3f} A refused (Result 3)", setpoint_a));
            break;
          case SetPointResult::kRejected:
            throw DeviceError("cycler", fmt::format("set point {:.3f} A rejected", setpoint_a));
        }
      }
      const auto lateness = pacer_.wait_for_tick(k + 1);
      if (pacer_.real_time()) result.tick_lateness_ms.push_back(std::chrono::duration<double, std::milli>(lateness).count());
      const StandReading reading = cycler_.read();
      ++result.ticks;
      SampleRow sample;
      sample.time_s = static_cast<double>(k + 1) * tick_s;
      sample.set_current_a = setpoint_a;
      sample.cycler_current_a = reading.cycler_current_a;
      sample.battery_current_a = reading.battery_current_a;
      sample.string_voltage_v = reading.string_voltage_v;
      if (!reading.pack_voltage_v.empty()) sample.pack1_voltage_v = reading.pack_voltage_v[0];
      if (reading.pack_voltage_v.size() > 1) sample.pack2_voltage_v = reading.pack_voltage_v[1];
      sample.relay_closed = connected_ohm_ != 0;
      if (connected_ohm_ != 0) sample.parasitic_resistance_ohm = connected_ohm_;
      try {
        recorder_.sample(sample);
      } catch (const std::exception& e) {
        throw RecorderFailure(e.what());
      }
      apply(analysis_.on_sample(sample));

      if (reading.stat != kStatActive) {
        const bool voltage = is_voltage_end(reading.rf2);
        result.outcome = voltage ? RunOutcome::kCompleted : RunOutcome::kFailed;
        result.reached_cutoff = voltage;
        result.reason = fmt::format("the cycler ended the test at {:.1f} s (Stat {}, RF1 {}, RF2 {}{})", sample.time_s,
                                    reading.stat, reading.rf1, reading.rf2, voltage ? ": voltage limit" : "");
        record_event(sample.time_s, voltage ? EventKind::kCutoff : EventKind::kError, result.reason);
        return;
      }
      for (std::size_t p = 0; p < reading.pack_voltage_v.size(); ++p) {
        if (reading.pack_voltage_v[p] <= plan.limits.pack_min_voltage_v) {
          result.outcome = RunOutcome::kCompleted;
          result.reached_cutoff = true;
          result.reason = fmt::format("pack {} reached {:.3f} V (cut-off {:.2f} V) at {:.1f} s", p + 1,
                                      reading.pack_voltage_v[p], plan.limits.pack_min_voltage_v, sample.time_s);
          record_event(sample.time_s, EventKind::kCutoff, result.reason);
          return;
        }
      }
      if (reading.battery_current_a > plan.limits.max_discharge_current_a) {
        result.outcome = RunOutcome::kFailed;
        result.reason = fmt::format("battery current {:.2f} A above the {:.1f} A limit at {:.1f} s",
                                    reading.battery_current_a, plan.limits.max_discharge_current_a, sample.time_s);
        record_event(sample.time_s, EventKind::kError, result.reason);
        return;
      }
      if (progress_ && (k + 1) % 10 == 0) {
        progress_({sample.time_s, total_s, reading.pack_voltage_v, analysis_.status_line()});
      }
    } catch (const DeviceError& e) {
      if (!e.link_lost() || result.reconnects >= plan.max_reconnects) throw;
      record_event(now_s_, EventKind::kError, e.what());
      load_.open_all();  // relays fail open while the link is down
      connected_ohm_ = 0;
      if (!cycler_.reconnect()) throw;
      ++result.reconnects;
      cycler_.start_direct(setpoint_a);
      record_event(now_s_, EventKind::kReconnect, fmt::format("link re-established (reconnect {} of at most {}); resumed at {:.3f} A",
                                                    result.reconnects, plan.max_reconnects, setpoint_a));
    }
  }
  result.outcome = RunOutcome::kCompleted;
  result.reason = fmt::format("profile done ({:.1f} s)", total_s);
}

void Runner::stop_safely(RunResult& result) {
  machine_.transition(RunState::kStopping);
  // Each step runs even when an earlier one fails; the drivers bound each in time.
  std::vector<std::string> problems;
  try {
    cycler_.output_off();
  } catch (const std::exception& e) {
    problems.push_back(fmt::format("output off failed ({}); the cycler's watchdog stops it", e.what()));
  }
  try {
    load_.open_all();
  } catch (const std::exception& e) {
    problems.push_back(fmt::format("opening the relays failed ({})", e.what()));
  }
  if (!recorder_failed_) {
    try {
      apply(analysis_.finish());
      recorder_.event({now_s_, EventKind::kStateChange, fmt::format("stopping: {}", result.reason)});
      recorder_.flush();
    } catch (const std::exception& e) {
      recorder_failed_ = true;
      recorder_error_ = e.what();
    }
  }
  result.data_complete = !recorder_failed_;
  if (recorder_failed_) {
    if (result.outcome == RunOutcome::kCompleted) result.outcome = RunOutcome::kFailed;
    result.reason += fmt::format("; the store failed, data did not all reach it: {}", recorder_error_);
  }
  for (const auto& p : problems) result.reason += "; " + p;
  switch (result.outcome) {
    case RunOutcome::kCompleted: machine_.transition(RunState::kFinished); break;
    case RunOutcome::kAborted: machine_.transition(RunState::kAborted); break;
    default: machine_.transition(RunState::kFailed); break;
  }
  result.state = machine_.state();
}

RunResult Runner::run(const RunPlan& plan) {
  RunResult result;
  machine_.transition(RunState::kPreparing);
  try {
    prepare(plan);
    machine_.transition(RunState::kRunning);
    loop(plan, result);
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
  stop_safely(result);
  return result;
}

}  // namespace hilstand
