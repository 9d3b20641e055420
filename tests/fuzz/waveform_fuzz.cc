// libFuzzer target for the Maccor waveform reader (model/mwf.h), what a
// profile, `hilstand inspect` and hilstand-sim parse: any text either parses
// or is refused by line and field, every row it takes is one hilstand can
// play (a state C/D/R, a control I/P, a value >= 0, a positive duration, a
// voltage end or none), and what it takes writes out to text that reads back
// to the same rows, which write out to the same text.

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "fuzz_support.h"
#include "model/mwf.h"

using namespace hilstand;
using namespace hilstand::mwf;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* bytes, std::size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(bytes), size);
  const ParsedWaveform w = parse_waveform(text);
  for (const auto& e : w.errors) fuzz::check(e.rfind("line ", 0) == 0 || e == "the waveform has no rows");
  if (!w.ok()) return 0;
  fuzz::check(!w.rows.empty());
  for (const WaveformRow& r : w.rows) {
    fuzz::check(r.state == 'C' || r.state == 'D' || r.state == 'R');
    fuzz::check(r.control == 'I' || r.control == 'P');
    fuzz::check(r.value >= 0 && r.duration_s > 0);
    fuzz::check(r.end_mode == kEmpty ? r.end_operation.empty() : r.end_operation == "<=" || r.end_operation == ">=");
    for (double v : {0.0, 3.7, 40.0}) {
      const double i = r.current_a(v);
      fuzz::check(i == i);  // never NaN
      fuzz::check(r.state == 'D' ? i >= 0 : r.state == 'C' ? i <= 0 : i == 0);
    }
  }
  (void)check_waveform(w.rows, waveform_name(text), WaveformLimits{});
  // Written and read again: the same rows, and the text a fixed point.
  const std::string once = format_waveform(w.rows);
  const ParsedWaveform again = parse_waveform(once);
  fuzz::check(again.ok());
  fuzz::check(again.rows == w.rows);
  fuzz::check(format_waveform(again.rows) == once);
  return 0;
}
