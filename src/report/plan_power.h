#pragma once
// Fig. 6, predicted: the flight plan's median power demand (Eqs. 11-12, string
// B1,2) at the run's sample times, with the plan's lower/upper fractions. The
// store has no column for it, so it is recomputed from the plan: the one the
// report was given, or the run's own, found in its settings.

#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "demand/power_demand.h"
#include "records/run_record.h"
#include "report/report_data.h"

namespace hilstand::report {

// Each flight plan read once per report, or why it could not be.
class PlanCache {
 public:
  // The plan's demand, or nullptr with `why_not` set: the copy stored with the
  // run when it has one (schema version 7), else the file at `path`.
  const PowerDemand* get(const std::string& path, std::string& why_not);
  const PowerDemand* get(const RunInfo& info, const std::string& path, std::string& why_not);
  // A run that predicted against a recorded profile ([flight_plan] recorded):
  // the same demand, rebuilt from the run's settings (its packs and initial
  // SOC turn a current profile into power); nullptr with `why_not` set.
  const PowerDemand* get_recorded(const RunInfo& info, std::string& why_not);

 private:
  std::map<std::string, std::pair<std::unique_ptr<PowerDemand>, std::string>> cache_;
  std::map<std::int64_t, std::unique_ptr<PowerDemand>> recorded_;  // by run id
};

// The run's record (records/run_record.h); nullopt when it holds none that
// reads (settings that are not a JSON object, or a key of the wrong type).
std::optional<records::RunRecord> stored_record(const RunInfo& info);

// The recorded demand profile the run predicted against, from its settings; nullopt when none.
std::optional<std::string> run_recorded_demand(const RunInfo& info);

// The run's flight plan, from its record (records/run_record.h). A run with
// the plan stored (schema version 7) gets the
// path as it used it; an older run's relative path is taken beside the
// experiment file when it is there. nullopt when the settings name none.
std::optional<std::string> run_flight_plan(const RunInfo& info);

// Fills p.predicted_w / predicted_wh and p.flight_plan (the plan used, or why
// there is none; a plan that cannot be read is also a warning). Returns the
// plan's demand (owned by `plans`), or nullptr.
const PowerDemand* add_predicted_power(PowerSeries& p, const RunInfo& info, const ReportOptions& options,
                                       PlanCache& plans, std::vector<std::string>& warnings);

// What a completed run replayed, to set against its plan (replay_against_demand):
// its length, and the string's energy at the set point (the battery current
// where no set point was recorded), the parasitic load's left out.
ReplayedLoad replayed_load(const SampleSeries& s);

}  // namespace hilstand::report
