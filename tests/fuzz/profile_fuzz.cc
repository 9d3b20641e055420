// libFuzzer target for CSV load profiles: the numeric-table parser and the
// profile checks behind load_profile(path), on text. A profile that loads must
// keep the promises of model/load_profile.h.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "common/table.h"
#include "fuzz_support.h"
#include "model/load_profile.h"

using namespace hilstand;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* bytes, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(bytes), size);
  fuzz::expect_only_input_errors([&] {
    const NumericTable table = parse_numeric_table(text, "fuzz-input.csv");
    fuzz::check(table.rows.size() == table.row_lines.size());
    for (const auto& row : table.rows) fuzz::check(row.size() == table.columns.size());
    const LoadProfile p = profile_from_table(table);
    fuzz::check(p.time_s.size() >= 2 && p.time_s.size() == p.value.size());
    for (std::size_t i = 0; i < p.time_s.size(); ++i) {
      fuzz::check(std::isfinite(p.time_s[i]) && std::isfinite(p.value[i]));
      // A time may repeat (an instantaneous change), never go back; the last row at a time holds from it on.
      if (i > 0) fuzz::check(p.time_s[i] >= p.time_s[i - 1]);
      if (i + 1 == p.time_s.size() || p.time_s[i + 1] > p.time_s[i]) fuzz::check(p.value_at(p.time_s[i]) == p.value[i]);
    }
    fuzz::check(p.end_s() > p.start_s());
    fuzz::check(p.nominal_step_s() > 0);
    fuzz::check(p.value_at(p.start_s() - 1) == p.value.front() && p.value_at(p.end_s() + 1) == p.value.back());
    (void)p.value_at(0.5 * (p.start_s() + p.end_s()));
  });
  return 0;
}
