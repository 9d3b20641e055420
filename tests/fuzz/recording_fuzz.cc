// libFuzzer target for recorded lab data: data::parse_recording (what
// estimate --data, prognose --data and simulate --profile read) on text, by
// name and with a --columns choice. A recording that reads must keep the
// promises of data/recording.h.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "data/recording.h"
#include "fuzz_support.h"

using namespace hilstand;

namespace {

void check(const data::Recording& r) {
  fuzz::check(!r.time_s.empty() && r.lines.size() == r.time_s.size());
  std::size_t repeated = 0;
  for (std::size_t k = 0; k < r.size(); ++k) {
    fuzz::check(std::isfinite(r.time_s[k]));
    // A time may repeat the row before (kept, counted), never go back.
    if (k > 0) fuzz::check(r.time_s[k] >= r.time_s[k - 1] && r.lines[k] > r.lines[k - 1]);
    if (k > 0 && r.time_s[k] == r.time_s[k - 1]) ++repeated;
  }
  fuzz::check(repeated == r.repeated_times);
  for (const auto* q : {&r.current_a, &r.voltage_v, &r.power_w, &r.motor_current_a}) {
    fuzz::check(q->empty() || q->size() == r.size());
    for (double v : *q) fuzz::check(std::isfinite(v));
  }
  fuzz::check(r.pack_voltage_v.size() <= 8);
  for (const auto& p : r.pack_voltage_v) fuzz::check(p.size() == r.size());
  fuzz::check(!r.notes.empty());
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* bytes, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(bytes), size);
  fuzz::expect_only_input_errors([&] { check(data::parse_recording(text, "fuzz-input.csv")); });
  fuzz::expect_only_input_errors([&] {
    data::ReadOptions o;
    o.columns = data::parse_column_choices("time=Elapsed:min,current=I:mA");
    o.discharge = data::DischargeSign::kNegative;
    check(data::parse_recording(text, "fuzz-input.csv", o));
  });
  return 0;
}
