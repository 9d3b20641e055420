// libFuzzer target for simulated-rig files: sim::parse_rig_file on the input as
// profiles/rigs/fuzz-input.toml in a copy of tests/fuzz/fixtures, where the
// shipped rig's "../batteries/..." pack files exist.

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "fuzz_support.h"
#include "sim/rig_file.h"

using namespace hilstand;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* bytes, std::size_t size) {
  static const fuzz::WorkDir dir("rig");
  const std::string_view text(reinterpret_cast<const char*>(bytes), size);
  const std::string path = dir.write("profiles/rigs/fuzz-input.toml", text);
  fuzz::expect_only_input_errors([&] {
    const sim::RigConfig rig = sim::parse_rig_file(path, text);
    fuzz::check(!rig.channels.empty());
    for (const auto& f : rig.faults) (void)sim::fault_kind_name(f.kind);
  });
  return 0;
}
