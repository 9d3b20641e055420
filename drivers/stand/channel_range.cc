// check_channel_range (stand_sources.h): what the channel can sink or source
// against what the experiment asks of it. A profile beyond the range fails the
// run once the cycler stops following its set point ("is another client
// driving the channel?"); a limit beyond it never acts.

#include <fmt/format.h>

#include <cmath>

#include "common/table.h"
#include "stand/stand_sources.h"

namespace hilstand {

void check_channel_range(const experiments::Experiment& e, double range_a, const std::string& where,
                         StandSources& at, const std::string& run, std::vector<Diagnostic>& out) {
  for (auto [key, value] : {std::pair{"max_discharge_current", e.safety.max_discharge_current_a},
                            std::pair{"max_charge_current", e.safety.max_charge_current_a}}) {
    if (!(value > range_a)) continue;
    out.push_back(at.at("safety", key,
                        fmt::format("{}: '{}' = {} A is beyond the {} A current range of {}: the channel can never "
                                    "reach it, so the limit does not say what the run may do; set it at or below {} A",
                                    run, key, value, range_a, where, range_a)));
  }
  if (e.procedure || e.profile.time_s.empty() || e.profile.kind != LoadProfile::Kind::kCurrent) return;
  std::size_t worst = 0;
  for (std::size_t i = 1; i < e.profile.value.size(); ++i) {
    if (std::abs(e.profile.value[i]) > std::abs(e.profile.value[worst])) worst = i;
  }
  const double peak_a = e.profile.value[worst];
  if (!(std::abs(peak_a) > range_a)) return;
  std::int64_t line = 0, column = 0;
  const InputFile* stored = find_input(e.inputs, InputRole::kProfile, e.profile_path);
  if (stored && e.profile.waveform.empty()) {  // a CSV table; a waveform's rows are no table
    const NumericTable table = parse_numeric_table(stored->content, e.profile_path);
    const auto col = table.find_column("current_a");
    if (col && worst < table.row_lines.size()) {
      line = table.row_lines[worst];
      column = static_cast<std::int64_t>(*col + 1);
    }
  }
  out.push_back({e.profile_path, line, column,
                 fmt::format("{}: current_a = {} A ({}) is beyond the {} A current range of {}: the cycler cannot "
                             "follow it, and the run would stop when its current leaves the set point; scale the "
                             "profile to the channel or use a channel with a larger range",
                             run, peak_a, peak_a > 0 ? "discharge" : "charge", range_a, where)});
}

}  // namespace hilstand
