#pragma once
// RunSettings: the settings of one analysis of a run's samples, what the online
// prognoser (prognosis/prognoser.h) is built from. The live analysis takes
// them from the experiment (run_settings); `hilstand run` records the resolved
// experiment in runs.settings_json, and settings_from_run reads them back from
// it through records/run_record.h, the only code that knows that record's keys. A re-analysis
// starts from the run's own and changes what a small prognoser file gives
// (README.md beside this file).

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/input_file.h"
#include "demand/flight_plan.h"
#include "experiments/experiment.h"
#include "demand/power_demand.h"
#include "model/battery_model.h"
#include "prognosis/prognoser.h"

namespace hilstand::analysis {

struct PackSettings {
  std::string battery_path;  // the parameter file
  double q_max_c = 0;        // the paper identifies q_max and R_s per pack (Section 3)
  double R_s_ohm = 0;
};

struct RunSettings {
  double prediction_interval_s = 30.0;
  double load_bound_fraction = 0.3;   // +- on the plan's median power demand (Section 4.1)
  double detection_threshold_a = 0;   // 0: the detector's default
  int detection_debounce_samples = DetectorSettings{}.consecutive_samples;
  std::size_t completion_samples = CompletionOptions{}.samples;  // 0: no completion probability
  double initial_soc = 1.0;
  double cutoff_v = 17.0;  // per pack
  std::uint64_t seed = 0;  // the completion probability's sampling
  std::string flight_plan_path;
  // Instead of a flight plan: a recorded current or power profile the demand
  // is made from (demand/recorded_demand.h). Neither: estimates only.
  std::string recorded_demand_path;
  std::vector<PackSettings> packs;  // in string order
};

// The settings of an analysis of the run `r` records: the one mapping from a
// run's record to its prognoser's settings.
RunSettings run_settings(const records::RunRecord& r);
// The settings of the live analysis of `e`, as `hilstand run` uses them (those
// of its record, experiments::run_record).
RunSettings run_settings(const experiments::Experiment& e);

// The settings the live analysis of a run used, from its runs.settings_json
// (records::read_run_record). `where` names the run in messages. Throws
// InputError naming a missing key.
RunSettings settings_from_run(std::string_view settings_json, const std::string& where);

// Applies a prognoser file (every key optional; see README.md) to `s`.
// Relative paths are taken from the file's directory. Throws InputError
// listing every problem with file:line:column.
void apply_prognoser_file(const std::string& path, RunSettings& s);
void apply_prognoser_text(const std::string& path, std::string_view text, RunSettings& s);

// Where a stored run's files are read from: the copies stored with the run
// (schema version 7), by role and by the path as the run used it, so a run is
// re-analysed from its database alone, from any directory. A file the run has
// no copy of (a run from before version 7, or a file a prognoser file names)
// is read from the disk: as given, then beside `fallback_dir` (e.g. the
// database's directory).
class RunFiles {
 public:
  RunFiles(std::vector<InputFile> stored, std::string fallback_dir);
  // The bytes. Throws InputError naming the file and saying what would fix it.
  std::string read(InputRole role, const std::string& path, std::string_view what) const;
  bool has_stored() const { return !stored_.empty(); }

 private:
  std::vector<InputFile> stored_;
  std::string fallback_dir_;
};

// The prognoser's inputs: one parameter set per pack (the file with q_max and
// R_s applied), the prognoser settings. Throws InputError.
std::vector<BatteryParams> pack_params(const RunSettings& s, const RunFiles& files);
// The one place a run's prognoser is configured: `hilstand run` builds its live
// analysis with these, and `hilstand reprocess` its re-analyses.
PrognoserSettings prognoser_settings(const RunSettings& s);
// The B1,2 string's power demand along the plan, with the run's load bounds.
PowerDemand string_demand(const FlightPlan& plan, double load_bound_fraction);
// Whether the run predicts at all: it has a flight plan or a recorded demand.
bool has_demand(const RunSettings& s);
std::string find_file(const std::string& path, const std::string& fallback_dir, std::string_view what);

// The record `r` with the settings `s` (a re-analysis's, a prognoser file
// applied): what analyses.settings_json holds for it, in the run record's shape.
records::RunRecord with_settings(records::RunRecord r, const RunSettings& s);

}  // namespace hilstand::analysis
