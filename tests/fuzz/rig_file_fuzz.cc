// libFuzzer target for simulated-rig files: sim::parse_rig_file on the input as
// profiles/rigs/fuzz-input.toml in a copy of tests/fuzz/fixtures, where the
// shipped rig's "../batteries/..." pack files exist.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "fuzz_support.h"
#include "model/battery_file.h"
#include "sim/rig_file.h"

using namespace hilstand;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* bytes, std::size_t size) {
  static const fuzz::WorkDir dir("rig");
  const std::string_view text(reinterpret_cast<const char*>(bytes), size);
  const std::string path = dir.write("profiles/rigs/fuzz-input.toml", text);
  fuzz::expect_only_input_errors([&] {
    const sim::RigConfig rig = sim::parse_rig_file(path, text);
    fuzz::check(!rig.channels.empty());
    // Every number the simulator will use is finite: a unit conversion must not turn a large value into inf.
    auto finite = [](std::chrono::duration<double> d) { return std::isfinite(d.count()) && d.count() >= 0; };
    fuzz::check(finite(rig.physics_step) && finite(rig.watchdog));
    fuzz::check(std::isfinite(rig.noise.current_a) && std::isfinite(rig.noise.voltage_v) &&
                std::isfinite(rig.noise.aux_voltage_v) && std::isfinite(rig.noise.aux_current_a));
    for (const auto& ch : rig.channels) {
      for (const auto& pack : ch.packs) {
        // A weaker pack than its file may have q_max below C_max (rig_file.cc); every other rule holds.
        BatteryParams p = pack.params;
        p.C_max_c = std::min(p.C_max_c, p.q_max_c);
        fuzz::check(check_params(p).empty() && std::isfinite(pack.min_voltage_v));
      }
      for (const auto& relay : ch.relays) fuzz::check(std::isfinite(relay.resistance_ohm) && relay.resistance_ohm > 0);
    }
    for (const auto& f : rig.faults) {
      (void)sim::fault_kind_name(f.kind);
      fuzz::check(finite(f.at) && finite(f.duration) && finite(f.delay));
    }
  });
  return 0;
}
