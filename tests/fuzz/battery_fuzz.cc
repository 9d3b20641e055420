// libFuzzer target for battery parameter files: the input is written to
// profiles/batteries/fuzz-input.toml in a copy of tests/fuzz/fixtures, beside
// the shipped cell and pack files a [topology] may name (itself included).

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "fuzz_support.h"
#include "model/battery_file.h"

using namespace hilstand;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* bytes, std::size_t size) {
  static const fuzz::WorkDir dir("battery");
  const std::string_view text(reinterpret_cast<const char*>(bytes), size);
  const std::string path = dir.write("profiles/batteries/fuzz-input.toml", text);
  fuzz::expect_only_input_errors([&] {
    const BatteryFile file = parse_battery_file(path, text);
    fuzz::check(check_params(file.params).empty());  // a file that loads has a usable parameter set
  });
  return 0;
}
