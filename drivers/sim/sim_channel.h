#pragma once
// One simulated cycler channel: a battery string sunk by a direct-mode current
// set point, with the cycler's throttle, watchdog and safety limits, and noisy
// readings. No I/O and no clock of its own: the rig passes the time in.

#include <algorithm>
#include <cstdint>
#include <memory>
#include <limits>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include "macnet/records.h"
#include "maccor/execution.h"
#include "macnet/waveform.h"
#include "model/battery_string.h"
#include "sim/rig_file.h"

namespace hilstand::sim {

// The status codes and the (4,7) and (6,10) records are MacNet's own
// (macnet/records.h), shared with the client.
using macnet::ChannelReadings;
using macnet::SafetyLimits;
namespace stat = macnet::stat;
namespace rf1 = macnet::rf1;
namespace rf2 = macnet::rf2;
namespace direct_result = macnet::direct_result;

// A direct-mode set point as MacNet sends it. Values out of range (or NaN, for
// a key the request left out) mean "ignore"; Resistance 0 means "ignore".
struct DirectSetpoint {
  static constexpr double kAbsent = std::numeric_limits<double>::quiet_NaN();
  double current_a = kAbsent;
  double voltage_v = kAbsent;  // taken and echoed, but the simulator has no constant-voltage phase
  double power_w = kAbsent;
  double resistance_ohm = kAbsent;
  int current_range = 1;
  char mode = 'R';  // 'C' charge, 'D' discharge, 'R' rest
};

// Until (6,10) programs them, a simulated channel has no safety limits.
inline constexpr SafetyLimits kNoSafetyLimits{1e9, 0, 1e9, 1e9, 1e9, 1e9};

class SimChannel {
 public:
  // Largest current a set point may ask for; beyond it the set point is "out of range".
  static constexpr double kMaxCurrentA = 100.0;
  static constexpr double kMaxPowerW = 5000.0;
  // (6,8): at least 100 ms (10 ticks of 10 ms) between commands.
  static constexpr double kTickS = 0.01;
  static constexpr double kThrottleTicks = 10;

  SimChannel(const ChannelConfig& config, const NoiseConfig& noise, std::uint64_t seed, double watchdog_s);

  // (6,7). Returns the Result code.
  int start_direct(const DirectSetpoint& sp, const std::string& test_name, double now_s);
  // (6,2) with a procedure whose FastWave step plays `rows`: the channel plays
  // them on its own clock from now_s, ending each row early on its end
  // condition and the test at the last row's end (RF2 193). No direct-mode
  // watchdog: the waveform needs no controller. Returns the Result code.
  int start_waveform(const std::vector<macnet::WaveformRow>& rows, const std::string& test_name, double now_s);
  bool playing_waveform() const { return !wave_.empty(); }
  // (6,2) with a procedure of steps (maccor/procedure_file.h): the channel
  // runs it on its own clock against its string, as a tester does
  // (maccor/execution.h: modes, limits, end entries and gotos, loops, cycles),
  // with the Step, Cycle, StepTime and TestTime of its readings the
  // procedure's; the test ends at its End step (RF2 193), or when it cannot
  // go on (RF2 194). No direct-mode watchdog. Returns the Result code.
  int start_procedure(std::shared_ptr<const maccor::ProcedureFile> procedure, const std::string& test_name,
                      double now_s);
  bool running_procedure() const { return procedure_ != nullptr; }
  // A channel that never checks end entry `entry` (0-based) of procedure step
  // `step` from its next procedure on: a cycler that misses an end, to test
  // what watches it.
  void ignore_end(int step, std::size_t entry) {
    if (std::find(ignored_ends_.begin(), ignored_ends_.end(), std::pair{step, entry}) == ignored_ends_.end()) {
      ignored_ends_.emplace_back(step, entry);
    }
  }
  // The procedure's execution so far (its steps and records); nullptr when none was started.
  const maccor::Execution* procedure_execution() const;
  // (6,8). Returns the Result code; a rejected command changes nothing.
  int set_direct(const DirectSetpoint& sp, double now_s);
  int suspend(double now_s);  // (6,3): operator suspend
  int resume(double now_s);   // (6,4): only a suspended test
  int reset();                // (6,5): back to available, output off
  // (6,10): takes the limits and returns what it took (negative values are
  // refused and keep the previous limit).
  SafetyLimits set_safety(const SafetyLimits& limits);

  // One physics step of dt_s ending at now_s, with R_p_ohm across the string
  // (BatteryString::kOpen when no relay is closed). Checks watchdog and limits.
  void step(double dt_s, double now_s, double R_p_ohm);

  ChannelReadings readings() const { return readings_; }
  // (4,4): each pack's voltage, then the battery current an external sensor sees
  // (cycler current + parasitic V / R_p), positive for discharge like the
  // battery model's input.
  std::vector<double> aux_values() const { return aux_; }

  const BatteryString& battery() const { return battery_; }
  int stat() const { return readings_.stat; }
  // The current the cycler sinks now (positive = discharge), 0 unless active.
  double load_current_a() const;
  const std::string& test_name() const { return test_name_; }
  const DirectSetpoint& setpoint() const { return setpoint_; }

 private:
  void end_test(int rf2_code);
  void sample_sensors(double R_p_ohm);
  // The channel's safety limits and the packs' aux minimums on the last
  // readings; ends the test (false) on the first that is passed.
  bool check_limits(double i_load_a);
  int rf1_for_mode() const;
  bool valid_test_name(const std::string& name) const;
  // The waveform's row at test time t_s (the last row past the end).
  void seek_row(double t_s);

  ChannelConfig config_;
  NoiseConfig noise_;
  double watchdog_s_;
  BatteryString battery_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> unit_normal_{0.0, 1.0};

  DirectSetpoint setpoint_;
  bool current_usable_ = false;  // a set point must be active at (6,7) to be usable in (6,8)
  bool power_usable_ = false;
  bool resistance_usable_ = false;
  SafetyLimits limits_ = kNoSafetyLimits;
  std::string test_name_;
  std::optional<double> last_command_s_;   // for the throttle
  double last_setpoint_s_ = 0;             // for the watchdog
  double test_start_s_ = 0;
  double step_start_s_ = 0;
  ChannelReadings readings_;
  std::vector<double> aux_;
  // A test the channel runs on its own clock (a waveform, a procedure): no
  // set points, readings from zero, active from now_s.
  void begin_own_clock_test(const std::string& test_name, double now_s);
  struct Procedure;  // a procedure being run: its file, options and run (sim_channel.cc)
  void step_procedure(double dt_s, double R_p_ohm);
  std::shared_ptr<Procedure> procedure_;  // null unless a procedure runs (or ran, until reset)
  double procedure_current_a_ = 0;        // the current its step set for the tick in progress
  std::vector<std::pair<int, std::size_t>> ignored_ends_;
  std::vector<macnet::WaveformRow> wave_;  // the waveform playing; empty in direct mode
  std::vector<double> wave_end_s_;         // each row's end on the test clock
  std::size_t wave_row_ = 0;
};

// Parallel combination of the closed resistances; kOpen when none is closed.
double parallel_resistance_ohm(const std::vector<double>& closed_ohm);

}  // namespace hilstand::sim
