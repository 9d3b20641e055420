#pragma once
// Recorded data checked against the battery a command uses them with
// (src/datacheck): a file that cannot come from that pack is refused, exit 2,
// with the likely cause and the option that would read it right.

#include <fmt/format.h>

#include <cstdint>
#include <string>
#include <string_view>

#include "data/recording.h"
#include "data_args.h"
#include "datacheck/data_check.h"
#include "model/battery_file.h"
#include "model/validity.h"

namespace hilstand::cli {

// The battery first: a file is judged against a physical battery only, at the
// largest discharge current the file holds.
// `what` names the battery's role in the refusal ("the start parameters").
inline void check_data(const data::Recording& r, const BatteryFile& battery, datacheck::Use use, const DataArgs& a,
                       std::string_view what = {}) {
  require_valid(battery.params, battery.path, {largest_discharge_current_a(r.current_a)}, what);
  if (a.unchecked) {
    if (!a.quiet) fmt::print(stderr, "  not checked against {} (--unchecked-data)\n", battery.path);
    return;
  }
  datacheck::refuse_if_any(datacheck::check_recording(r, battery.params, use), r.path, battery.path);
}

// Stops the command when an SOC estimate leaves the range a pack can have.
inline void check_soc(double soc, double time_s, std::int64_t line, const std::string& data_path,
                      const BatteryFile& battery, const DataArgs& a) {
  if (a.unchecked) return;
  if (auto f = datacheck::check_soc_estimate(soc, time_s, line)) {
    datacheck::refuse_if_any({*f}, data_path, battery.path);
  }
}

}  // namespace hilstand::cli
