#pragma once
// Where the hardware would be, for the runner's and the orchestrator's tests:
// a two-pack string on the real model behind a cycler and a relay bank that
// record what they were asked and misbehave on request.

#include <fmt/format.h>

#include <atomic>
#include <cmath>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "model/battery_file.h"
#include "model/battery_string.h"
#include "runner/runner.h"

namespace hilstand::fakes {

inline BatteryParams edge() {
  return load_battery_file(std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/edge540-pack.toml").params;
}

// A stand where the hardware would be: a two-pack string on the real model,
// with a cycler and a relay bank that record what they were asked.
struct FakeStand : Cycler, ParasiticLoad {
  BatteryString string{{edge(), edge()}};
  double setpoint_a = 0;
  double R_p_ohm = BatteryString::kOpen;
  bool output_on = false;
  double time_s = 0;
  std::vector<std::string> calls;
  int fail_read_at_tick = -1, lose_link_at_tick = -1, too_fast_at_tick = -1;
  int reads = 0;
  bool reconnect_works = true;
  ChannelStatus status = ChannelStatus::kRunning;
  std::string status_detail;
  // Misbehaviours, from a read count on (-1: never).
  bool relay_stuck = false;        // the bank takes commands and does nothing
  bool ignore_setpoints = false;   // (6,8) taken, output unchanged
  int too_fast_from_tick = -1;     // every set point refused from here on
  int bad_pack1_from_read = -1;    // pack 1 then reads bad_pack1_v
  double bad_pack1_v = 0;
  int charge_from_read = -1;       // the string is charged at 5 A (another client)
  int sneak_close_at_read = -1;    // another client closes 1 ohm across the string
  int foreign_every_reads = 0;     // another client's 5 A slips in on every n-th reading
  // A waveform played on the cycler's clock (start_waveform): its test time runs
  // at clock_rate of ours; from a read count on it goes back, or stands still,
  // or the cycler ends the test early.
  std::optional<WaveformPlay> wave;
  double wave_start_s = 0;
  double clock_rate = 1.0;
  int clock_back_at_read = -1, clock_stall_from_read = -1, end_at_read = -1;
  int set_points = 0;
  double wave_time_s() const { return (time_s - wave_start_s) * clock_rate; }

  StandInfo identify() override { return {"fake", 1, 3}; }
  void program_limits(const CyclerLimits& l) override { calls.push_back(fmt::format("limits {:.1f}", l.v_min_v)); }
  DirectStart start_direct(double current_a) override {
    calls.push_back("start");
    output_on = true;
    setpoint_a = current_a;
    return DirectStart::kStarted;
  }
  WaveformStarted start_waveform(const WaveformPlay& play) override {
    calls.push_back("waveform");
    wave = play;
    wave_start_s = time_s;
    output_on = true;
    setpoint_a = play.current_a.front();
    return {"HSTEST", play.current_a.size(), play.current_a.size() * play.tick_s, "in memory", false};
  }
  SetPointResult set_current(double current_a) override {
    ++set_points;
    if (reads == too_fast_at_tick) return SetPointResult::kTooFast;
    if (too_fast_from_tick >= 0 && reads >= too_fast_from_tick) return SetPointResult::kTooFast;
    if (ignore_setpoints) return SetPointResult::kOk;
    setpoint_a = current_a;
    return SetPointResult::kOk;
  }
  void advance(double dt_s) {
    if (wave && output_on) {
      // The row in force over this step, on the cycler's clock.
      const auto row = static_cast<std::size_t>(std::floor(wave_time_s() / wave->tick_s + 1e-9));
      if (row < wave->current_a.size()) setpoint_a = wave->current_a[row];
    }
    string.step(output_on ? setpoint_a : 0.0, R_p_ohm, dt_s);
    time_s += dt_s;
    if (wave && output_on && wave_time_s() >= wave->current_a.size() * wave->tick_s - 1e-9) {
      status = ChannelStatus::kEndedNormally;  // the waveform played out
      status_detail = "Stat 4, RF1 31, RF2 193";
    }
  }
  StandReading read() override {
    ++reads;
    if (reads == fail_read_at_tick) throw DeviceError("cycler", "garbage reply");
    if (reads == lose_link_at_tick) throw DeviceError("cycler", "connection reset", true);
    if (reads == sneak_close_at_read) R_p_ohm = 1.0;
    StandReading r;
    r.test_time_s = wave ? wave_time_s() : time_s;
    if (reads >= clock_back_at_read && clock_back_at_read >= 0) r.test_time_s -= 5.0;
    if (reads >= clock_stall_from_read && clock_stall_from_read >= 0) r.test_time_s = 0.1 * clock_stall_from_read;
    if (reads == end_at_read) {
      status = ChannelStatus::kEndedNormally;
      status_detail = "Stat 4, RF1 31, RF2 193";
    }
    r.cycler_current_a = output_on ? setpoint_a : 0.0;
    if (charge_from_read >= 0 && reads >= charge_from_read && output_on) r.cycler_current_a = -5.0;
    if (foreign_every_reads > 0 && reads % foreign_every_reads == 0 && output_on) r.cycler_current_a = 5.0;
    r.string_voltage_v = string.voltage_v();
    r.battery_current_a = r.cycler_current_a + string.parasitic_current_a(R_p_ohm);
    r.pack_voltage_v = {string.pack_voltage_v(0), string.pack_voltage_v(1)};
    if (bad_pack1_from_read >= 0 && reads >= bad_pack1_from_read) r.pack_voltage_v[0] = bad_pack1_v;
    r.status = status;
    r.status_detail = status_detail;
    return r;
  }
  void output_off() override {
    calls.push_back("off");
    output_on = false;
  }
  bool reconnect() override {
    calls.push_back("reconnect");
    return reconnect_works;
  }
  void connect(double resistance_ohm) override {
    calls.push_back(fmt::format("connect {:g}", resistance_ohm));
    if (!relay_stuck) R_p_ohm = resistance_ohm;
  }
  void open_all() override {
    calls.push_back("open");
    if (!relay_stuck) R_p_ohm = BatteryString::kOpen;
  }
};

struct VirtualPacer : Pacer {
  FakeStand& stand;
  std::atomic<bool>* stop_at_tick_flag = nullptr;
  long stop_tick = -1;
  bool pretend_real_time = false;
  long late_from_tick = -1;  // from here on every tick starts 150 ms late
  explicit VirtualPacer(FakeStand& s) : stand(s) {}
  std::chrono::nanoseconds wait_for_tick(long tick) override {
    stand.advance(0.1);
    if (tick == stop_tick && stop_at_tick_flag) stop_at_tick_flag->store(true);
    if (late_from_tick >= 0 && tick >= late_from_tick) return std::chrono::milliseconds(150);
    return {};
  }
  bool real_time() const override { return pretend_real_time; }
};

struct MemoryRecorder : RunRecorder {
  std::vector<SampleRow> samples;
  std::vector<SampleRow> final_samples;  // the one after the stop
  std::vector<EventRow> events;
  int flushes = 0;
  int fail_after_samples = -1;
  void sample(const SampleRow& s) override {
    if (fail_after_samples >= 0 && static_cast<int>(samples.size()) >= fail_after_samples) {
      throw std::runtime_error("disk I/O error");
    }
    samples.push_back(s);
  }
  // Kept apart, so that the counts of the run's own samples stay what they are.
  void final_sample(const SampleRow& s) override { final_samples.push_back(s); }
  void estimate(const EstimateRow&) override {}
  void parasitic(const ParasiticRow&) override {}
  void prediction(const PredictionRow&) override {}
  void event(const EventRow& e) override { events.push_back(e); }
  std::vector<StepRow> steps;
  void step(const StepRow& s) override { steps.push_back(s); }
  void flush() override {
    if (fail_after_samples >= 0) throw std::runtime_error("disk I/O error");
    ++flushes;
  }
  bool has_event(EventKind kind) const {
    for (const auto& e : events) {
      if (e.kind == kind) return true;
    }
    return false;
  }
};

struct NoAnalysis : LiveAnalysis {
  int samples = 0;
  AnalysisOutput on_sample(const SampleRow&) override {
    ++samples;
    return {};
  }
  AnalysisOutput finish() override { return {}; }
  std::string status_line() const override { return ""; }
};

inline RunPlan constant_plan(double current_a, double duration_s) {
  RunPlan plan;
  for (int k = 0; k <= static_cast<int>(duration_s * 10); ++k) {
    plan.profile.time_s.push_back(k / 10.0);
    plan.profile.value.push_back(current_a);
  }
  return plan;
}

}  // namespace hilstand::fakes
