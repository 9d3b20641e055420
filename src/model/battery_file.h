#pragma once
// Battery parameter files (profiles/batteries/*.toml): a full parameter set, or
// a cell file times a series/parallel topology, with optional overrides.

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "model/battery_model.h"

namespace hilstand {

// Where a fitted parameter set came from ([provenance], written by `hilstand
// fit`; keys in src/model/README.md, "Provenance"). Read and checked, never
// compared: the parameters are what every command uses.
struct ProvenanceSource {
  std::string name;
  std::string source;  // a file path, or "run 4 pack 1 in results.db"
  std::string sha256;  // 64 lowercase hex digits
  std::int64_t rows = 0;
  double rmse_v = 0;
  std::optional<double> initial_soc;  // the source's initial SOC, given or fitted
};

struct Provenance {
  std::string tool;              // "hilstand fit"
  std::string hilstand_version;
  std::string date_utc;          // "2025-01-31T12:00:00Z"
  std::string start;             // the start parameter file
  std::vector<std::string> free; // parameter keys, as in [parameters]
  double rmse_v = 0;             // over every row of every source
  std::string solver;            // e.g. "Ceres Solver 2.1.0, Levenberg-Marquardt"
  std::int64_t iterations = 0;
  std::string termination;       // "CONVERGENCE", "NO_CONVERGENCE", ...
  std::vector<ProvenanceSource> sources;
};

struct BatteryFile {
  std::string path;
  std::string name;
  std::string source;  // where the numbers come from
  std::string kind;    // "cell", "pack" or empty
  BatteryParams params;
  std::optional<Provenance> provenance;
  // The bytes of every file read for it, (path, bytes): this file first, then
  // each [topology] cell file it includes, as the include resolved the path.
  std::vector<std::pair<std::string, std::string>> files_read;
};

// Loads and checks a battery file. Every problem (syntax, missing or unknown key,
// wrong unit, bad sign, C_b not positive over SOC 0..1) is reported at once in
// one InputError, each with file, line and key.
BatteryFile load_battery_file(const std::string& path);
// The same from text in memory; `path` names it in messages and anchors a
// topology's relative cell path.
BatteryFile parse_battery_file(const std::string& path, std::string_view text);
// As above, an included cell file's bytes given by `read_cell` (e.g. from a
// run's stored inputs), which throws InputError for a file it does not have.
BatteryFile parse_battery_file(const std::string& path, std::string_view text,
                               const std::function<std::string(const std::string& cell_path)>& read_cell);

// The text of a battery file with the full parameter set (no topology), the
// [battery] table and the provenance when there is one: what
// parse_battery_file reads back to the same values, bit for bit.
std::string format_battery_file(const BatteryFile& file);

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
