#pragma once
// Battery parameter files (profiles/batteries/*.toml): a full parameter set, or
// a cell file times a series/parallel topology, with optional overrides.

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "model/battery_model.h"

namespace hilstand {

struct BatteryFile {
  std::string path;
  std::string name;
  std::string source;  // where the numbers come from
  BatteryParams params;
};

// Loads and checks a battery file. Every problem (syntax, missing or unknown key,
// wrong unit, bad sign, C_b not positive over SOC 0..1) is reported at once in
// one InputError, each with file, line and key.
BatteryFile load_battery_file(const std::string& path);
// The same from text in memory; `path` names it in messages and anchors a
// topology's relative cell path.
BatteryFile parse_battery_file(const std::string& path, std::string_view text);

// A pack of `series` cells in series, each of `parallel` cells in parallel
// (parallel may be fractional, to scale to a measured capacity). Charges and
// capacitances scale by parallel / series for capacitances, parallel for
// charges; resistances by series / parallel. Time constants R·C are unchanged
// and so is the OCV curve, times `series` in voltage.
BatteryParams scale_cell_to_pack(const BatteryParams& cell, double series, double parallel);

// The paper identifies only q_max and R_s per pack (Section 3).
struct PackOverrides {
  std::optional<double> q_max_c;
  std::optional<double> R_s_ohm;
};
BatteryParams apply_overrides(BatteryParams p, const PackOverrides& o);

// Physical checks on a parameter set; each problem names the parameter.
std::vector<std::string> check_params(const BatteryParams& p);

}  // namespace hilstand
