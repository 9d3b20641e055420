// libFuzzer target for campaign files (and experiment files read as a plan):
// the input is written to experiments/fuzz-input.toml in a copy of
// tests/fuzz/fixtures beside the shipped paper-*.toml, which it may list or
// take as its base, and read with read_plan as `hilstand run` and `validate` do.

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "experiments/experiment.h"
#include "fuzz_support.h"

using namespace hilstand;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* bytes, std::size_t size) {
  static const fuzz::WorkDir dir("campaign");
  const std::string path =
      dir.write("experiments/fuzz-input.toml", std::string_view(reinterpret_cast<const char*>(bytes), size));
  fuzz::expect_only_input_errors([&] {
    const auto loaded = experiments::read_plan(path);
    fuzz::check(loaded.ok() == loaded.value.has_value());
    for (const auto& d : loaded.diagnostics) fuzz::check(!d.message.empty());
    if (loaded.value) {
      fuzz::check(!loaded.value->experiments.empty());
      for (const auto& e : loaded.value->experiments) (void)records::to_json(experiments::run_record(e));
    }
  });
  return 0;
}
