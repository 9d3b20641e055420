#pragma once
// What a stored run's prognoser is built from, rebuilt from the run's record
// (records/run_record.h) and the files stored with it: its packs' parameters
// and the string's power demand. The re-analysis (src/analysis) and the report
// (src/report, the recorded demand it draws) both rebuild them here, so the
// report needs neither the runner nor the prognoser to draw a run.

#include <string>
#include <string_view>
#include <vector>

#include "common/input_file.h"
#include "demand/flight_plan.h"
#include "demand/power_demand.h"
#include "model/battery_model.h"
#include "records/run_record.h"

namespace hilstand::run_inputs {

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

// `path` as given, or beside `fallback_dir`; throws InputError naming `what`.
std::string find_file(const std::string& path, const std::string& fallback_dir, std::string_view what);

struct RunInputs {
  std::vector<BatteryParams> packs;  // in string order
  PowerDemand demand;                // the string's demand along the plan, with the load bounds
};

// One parameter set per pack of `r`: its battery file with the recorded q_max
// and R_s applied. Throws InputError.
std::vector<BatteryParams> pack_params(const records::RunRecord& r, const RunFiles& files);
// The packs and the demand `r` names: a recorded demand, a flight plan, or
// none (a run that is estimated, never predicted). Throws InputError for a
// file that is missing or does not load.
RunInputs inputs_of(const records::RunRecord& r, const RunFiles& files);

// The B1,2 string's power demand along the plan, with the run's load bounds.
PowerDemand string_demand(const FlightPlan& plan, double load_bound_fraction);
// The demand of a run with no plan: the prognoser still takes one, and this
// one, never used, says so.
PowerDemand no_demand(double load_bound_fraction);

}  // namespace hilstand::run_inputs
