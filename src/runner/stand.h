#pragma once
// What the runner needs of a test stand, one interface per device role
// (STYLE habit 6). drivers/ implements these over MacNet and the relay board;
// tests may implement them where hardware would be. No sockets here.

#include <algorithm>
#include <chrono>
#include <cstddef>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "common/safety_limits.h"
#include "model/mwf.h"

namespace hilstand {

// A device that stopped answering or answered nonsense: ends the run unless the
// link can be re-established.
class DeviceError : public std::runtime_error {
 public:
  DeviceError(std::string device, const std::string& what, bool link_lost = false)
      : std::runtime_error(device + ": " + what), device_(std::move(device)), link_lost_(link_lost) {}
  const std::string& device() const { return device_; }
  bool link_lost() const { return link_lost_; }

 private:
  std::string device_;
  bool link_lost_;
};

struct StandInfo {
  std::string system_id;
  int test_channels = 0;
  int aux_channels = 0;
};

// Whether the cycler is still running the channel's test. The device adapter
// maps its protocol's status codes to this (drivers/stand for MacNet's Stat
// and RF2); the runner knows no codes.
enum class ChannelStatus {
  kRunning,
  kEndedAtVoltageLimit,  // the cycler's own voltage limit ended the test: a cut-off
  kEndedNormally,        // the cycler's test ran to its end (a waveform played out)
  kEnded,                // anything else (suspended, a fault, reset on the tester)
};

// Where the cycler is in a test it runs on its own (a procedure), as its
// status gives it: the step (1-based, as the procedure numbers them), the
// cycle, the step's time, and the capacity moved in the step (magnitude).
struct CyclerStep {
  int step = 0;
  int cycle = 0;
  double step_time_s = 0;
  double capacity_ah = 0;
};

// One reading of the channel and its auxiliary inputs, as the stand measures it.
struct StandReading {
  double test_time_s = 0;           // the cycler's own clock
  double cycler_current_a = 0;      // i_m*: what the cycler sinks, discharge positive
  double string_voltage_v = 0;      // V*
  double battery_current_a = 0;     // i*: external sensor on the string (includes any parasitic current)
  std::vector<double> pack_voltage_v;  // one per pack, from the aux inputs
  ChannelStatus status = ChannelStatus::kRunning;
  std::string status_detail;  // when not running, the device's own codes for why ("Stat 3, RF1 30, RF2 194")
  std::optional<CyclerStep> cycler_step;  // a cycler that reports it (MacNet's Step, Cycle, StepTime, Capacity)
};

// Limits the cycler enforces on its own, so the battery is protected even when
// the controller dies (safety tier 1).
struct CyclerLimits {
  double v_min_v = 0;
  double v_max_v = 0;
  double i_max_discharge_a = 0;
  double i_max_charge_a = 0;
};

// The cycler's own limits for a string of `packs` under the experiment's
// software limits: just outside them, so the cycler protects the battery when
// the controller cannot (src/runner/README.md, "Safety layers").
inline CyclerLimits cycler_limits_for(const SafetyLimits& software, std::size_t packs) {
  CyclerLimits limits;
  limits.v_min_v = static_cast<double>(packs) * (software.pack_min_voltage_v - 0.5);
  limits.v_max_v = static_cast<double>(packs) * software.pack_max_voltage_v;
  limits.i_max_discharge_a = software.max_discharge_current_a * 1.05;
  limits.i_max_charge_a = std::max(software.max_charge_current_a, 0.1);
  return limits;
}

enum class SetPointResult { kOk, kTooFast, kRejected };

// What start_direct found the channel doing, and so what it did: the first
// start, or after a lost link a channel still running, one the cycler's
// watchdog had suspended (resumed), or one that had ended (started anew).
enum class DirectStart { kStarted, kStillRunning, kResumedFromSuspended, kRestarted };
constexpr std::string_view describe(DirectStart s) {
  switch (s) {
    case DirectStart::kStarted: return "direct mode started";
    case DirectStart::kStillRunning: return "the channel was still running";
    case DirectStart::kResumedFromSuspended: return "the channel was suspended (the cycler's watchdog) and is resumed";
    case DirectStart::kRestarted: return "the channel had ended; direct mode started anew";
  }
  return "?";
}

// A whole current profile handed to the cycler to play on its own clock (a
// Maccor waveform and the procedure that plays it), instead of one set point
// a tick. current_a holds one sample per tick_s from the start.
struct WaveformPlay {
  std::vector<double> current_a;  // discharge positive
  double tick_s = 0.1;
  // The cycler's own end of the test: a discharge ends at or below this
  // string voltage, a charge at or above the other, even with no controller.
  double string_end_min_v = 0;
  double string_end_max_v = 0;
  // The clamps within a row, outside the ends (the cycler's safety limits).
  double string_limit_min_v = 0;
  double string_limit_max_v = 0;
  // A profile read from a Maccor waveform: its rows, played as they are
  // (power rows at constant power, the file's own limits and ends) instead
  // of rows written from current_a.
  std::vector<mwf::WaveformRow> rows;
};

// A Maccor procedure handed to the cycler to run on its own (the lab's .000
// file, as read), instead of set points: its name on the tester and its text.
struct ProcedureDelivery {
  std::string name;  // the file's stem: the tester finds it as Procedur/NAME.000
  std::string text;  // the file's bytes, delivered as they are
};

// What start_waveform or start_procedure did: where the files went and what is playing.
struct WaveformStarted {
  std::string name;     // the waveform's and the procedure's name on the tester
  std::size_t rows = 0;
  double duration_s = 0;
  std::string delivery;  // "uploaded to hilstand-sim", "written to /mnt/maccor", ...
  bool resumed = false;  // after a reconnect: the test was still playing
};

class TickLink;  // runner.h

class Cycler {
 public:
  virtual ~Cycler() = default;
  // The link this channel shares with others of its cycler, over which the
  // orchestrator carries every run's set points and readings of a tick
  // together (pipelined); nullptr: this cycler's calls are made one by one.
  virtual TickLink* tick_link() { return nullptr; }
  virtual StandInfo identify() = 0;
  virtual void program_limits(const CyclerLimits& limits) = 0;
  // Enters direct mode sinking `current_a`; the cycler's watchdog runs from here on.
  // Called again after a reconnect, it carries on from whatever state the channel is in.
  virtual DirectStart start_direct(double current_a) = 0;
  virtual SetPointResult set_current(double current_a) = 0;
  virtual StandReading read() = 0;
  // Stops the output (suspend). Must be safe to call in any state.
  virtual void output_off() = 0;
  // Re-establishes a lost link; false when it could not.
  virtual bool reconnect() = 0;
  // Plays `play` on the cycler's clock; from here on read().test_time_s is the
  // run's clock. Called again after a reconnect, it carries on with the test
  // still playing. Throws DeviceError when the cycler cannot (the default).
  virtual WaveformStarted start_waveform(const WaveformPlay& /*play*/) {
    throw DeviceError("cycler", "this cycler cannot play a waveform; use [profile] mode = \"direct\"");
  }
  // Delivers the procedure as start_waveform delivers a waveform's files and
  // starts it (Start Test); from here on read().test_time_s is the run's
  // clock and read().cycler_step where the cycler is in it. Called again after
  // a reconnect, it carries on with the test still running. Throws
  // DeviceError when the cycler cannot (the default).
  virtual WaveformStarted start_procedure(const ProcedureDelivery& /*procedure*/) {
    throw DeviceError("cycler", "this cycler cannot run a Maccor procedure ([profile] procedure)");
  }
};

// The parasitic resistor bank (relays) or an electronic load in constant-R mode.
class ParasiticLoad {
 public:
  virtual ~ParasiticLoad() = default;
  // Connects the channel(s) giving `resistance_ohm` (finite and positive; to
  // open everything, open_all()); throws DeviceError when it cannot.
  virtual void connect(double resistance_ohm) = 0;
  // Disconnects everything. Must be safe to call in any state.
  virtual void open_all() = 0;
  // Called once per tick of the run: a load with a host-loss watchdog is fed
  // here (cheaply, at most about once a second). Throws DeviceError like connect.
  virtual void keep_alive() {}
};

// Paces the 10 Hz loop: in real time on a steady clock, in virtual time by
// telling the simulated rig to advance. Returns how late the tick started.
class Pacer {
 public:
  virtual ~Pacer() = default;
  virtual std::chrono::nanoseconds wait_for_tick(long tick) = 0;
  virtual bool real_time() const = 0;
};

}  // namespace hilstand
