#pragma once
// Rig files (profiles/rigs/*.toml): what the simulated test stand is made of.
// Channels of the cycler, each with its battery string (packs in series, each
// with its own true parameters), its parasitic resistor bank (relay -> R_p),
// sensor noise, the cycler's watchdog, and scripted faults. Format in
// drivers/sim/README.md.

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "model/battery_model.h"

namespace hilstand::sim {

// One pack of a channel's string: its true parameters, already with the rig's
// per-pack deviations of q_max and R_s applied (paper Section 3: only these two
// vary from pack to pack).
struct PackConfig {
  std::string battery_path;  // resolved against the rig file's directory
  BatteryParams params;
  double min_voltage_v = 0;  // aux-input limit: the test ends (RF2 157) below it; 0 disables
};

// One relay of the bank: closing it puts resistance_ohm across the channel's string.
struct RelayConfig {
  int relay = 0;  // the relay board's channel number (1-based on the wire)
  double resistance_ohm = 0;
};

// A programmable electronic load (SCPI, constant-resistance mode) across the
// channel's string, in parallel with its relays ([channel.eload]).
struct EloadConfig {
  double min_resistance_ohm = 0.5;
  double max_resistance_ohm = 1000;
  // Host-loss watchdog at power-up: input off when nothing arrives for this
  // long (rig time); 0 disables. The host may change it (SYST:WDOG).
  std::chrono::duration<double> watchdog{3.0};
};

struct ChannelConfig {
  double initial_soc = 1.0;
  std::vector<PackConfig> packs;
  std::vector<RelayConfig> relays;
  std::optional<EloadConfig> eload;
};

// Standard deviations of the Gaussian sensor noise.
struct NoiseConfig {
  double current_a = 0;      // cycler channel current, (4,7) Current
  double voltage_v = 0;      // cycler string voltage, (4,7) Voltage
  double aux_voltage_v = 0;  // each pack's voltage on the aux inputs
  double aux_current_a = 0;  // the external current sensor on the aux inputs
};

enum class FaultKind {
  kDrop,       // close the connection(s)
  kStall,      // read requests but answer nothing for `duration`
  kDelay,      // answer each request `delay` late, for `duration`
  kGarbage,    // send `garbage` bytes instead of the next reply(s), for `duration`
  kStickRelay,  // relay `relay` stays `stuck_closed` whatever it is told, for `duration`
  // The cycler misbehaving rather than its link (target cycler):
  kIgnoreSetpoint,  // (6,8) is answered Result 0 and changes nothing, for `duration`
  kThrottle,        // every (6,8) is answered Result 3 (too fast) and changes nothing, for `duration`
  kAuxVoltage,      // (4,4) reports `voltage_v` for pack `pack` (1-based), for `duration`
  kForeignId,       // MacNet results carry an id of the simulator's own, not the request's, for `duration`
  // A procedure started (6,2) while it is active never checks end entry
  // `entry` (1-based) of step `step`: a tester that misses an end.
  kIgnoreEnd,
  // The electronic load (target eload): answers as if it obeyed, input on
  // and RES read back as set, but conducts nothing, for `duration`.
  kIgnoreEload
};
std::string_view fault_kind_name(FaultKind k);
std::optional<FaultKind> parse_fault_kind(std::string_view name);

enum class FaultTarget { kCycler, kRelay, kEload };

struct FaultConfig {
  FaultKind kind = FaultKind::kDrop;
  FaultTarget target = FaultTarget::kCycler;
  std::chrono::duration<double> at{0};        // rig time at which it starts
  std::chrono::duration<double> duration{0};  // 0 = until the end (stall, delay, garbage, stick)
  std::chrono::duration<double> delay{0};     // kDelay
  int relay = 0;                              // kStickRelay
  bool stuck_closed = false;                  // kStickRelay
  int pack = 0;                               // kAuxVoltage: 1-based
  double voltage_v = 0;                       // kAuxVoltage
  int step = 0, entry = 0;                    // kIgnoreEnd: 1-based
};

struct RigConfig {
  std::string path;
  std::string name;
  std::uint64_t seed = 1;
  std::string system_id = "hilstand-sim";
  std::chrono::duration<double> physics_step{0.1};  // integration step of the battery model
  std::chrono::duration<double> watchdog{2.0};      // MacNetDirectModeWD; 0 disables
  NoiseConfig noise;
  std::vector<ChannelConfig> channels;
  std::vector<FaultConfig> faults;
};

// The relay board's channel numbers (one board serves the rig) and the most channels a rig may have.
inline constexpr int kMaxRelay = 254;
inline constexpr std::size_t kMaxChannels = 1024;

// The [[channel_group]] spread's draw for (seed, rig channel, pack, which: 0 q_max, 1 R_s):
// uniform in [-1, 1), the same on every platform. A pack's deviation is its
// written one plus spread times this.
double channel_spread_unit(std::uint64_t seed, std::size_t channel, std::size_t pack, int which);

// Loads and checks a rig file and the battery files it names. Every problem is
// reported at once in one InputError, each as file:line:column.
RigConfig load_rig_file(const std::string& path);
// The same from text in memory; `path` names it and anchors relative battery paths.
RigConfig parse_rig_file(const std::string& path, std::string_view text);

}  // namespace hilstand::sim
