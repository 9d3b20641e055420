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
#include "run_inputs/run_inputs.h"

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

// Where a stored run's files are read from (run_inputs/run_inputs.h).
using run_inputs::RunFiles;

// The one place a run's prognoser is configured: `hilstand run` builds its live
// analysis with these, and `hilstand reprocess` its re-analyses.
PrognoserSettings prognoser_settings(const RunSettings& s);
// Whether the run predicts at all: it has a flight plan or a recorded demand.
bool has_demand(const RunSettings& s);

// The record `r` with the settings `s` (a re-analysis's, a prognoser file
// applied): what analyses.settings_json holds for it, in the run record's shape.
records::RunRecord with_settings(records::RunRecord r, const RunSettings& s);

}  // namespace hilstand::analysis
