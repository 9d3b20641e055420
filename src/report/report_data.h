#pragma once
// What a report shows, read from the results database: for each selected run
// its header, samples, estimates, predictions, parasitic estimates and events,
// the predicted power from its flight plan, and its prognostic metrics. Reads
// through store::ResultsReader (a query-only connection, schema checked by the
// store), so a report can be made while a run is writing.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "common/verdict.h"
#include "report/metrics.h"
#include "common/input_file.h"
#include "records/records.h"

namespace hilstand::store {
class ResultsReader;
}

namespace hilstand::report {

// Which runs: the given ids, in that order, or every run of a campaign in its order.
struct RunSelection {
  std::vector<std::int64_t> run_ids;
  std::optional<std::int64_t> campaign_id;
  // Which analysis of each run (estimates, predictions, parasitic estimates,
  // detections): an analysis id, or a name every selected run has (e.g. one
  // `hilstand reprocess --name` gave each run of a campaign). Empty: the live one.
  std::string analysis = {};
};

struct ReportOptions {
  MetricsOptions metrics;
  // The flight plan the predicted power of Fig. 6 comes from, for every run.
  // Empty: each run's own, found in its settings_json (a "flight_plan" key,
  // a path relative to the experiment file) when it is there.
  std::string flight_plan_path;
  // A series longer than this is reduced by min/max decimation (each bucket
  // keeps its first, lowest, highest and last point). 10 Hz for 3 h is 108000.
  std::size_t max_points_per_series = 200000;
};

struct RunInfo {
  std::int64_t id = 0;
  std::optional<std::int64_t> campaign_id, campaign_position;
  std::string campaign_name;
  std::string name, experiment_path, experiment_text, experiment_sha256;
  std::string hilstand_version, stand_identity;
  std::string started_at_utc, ended_at_utc;
  RunOutcome outcome = RunOutcome::kRunning;  // as stored
  std::string reason;
  std::string settings_json;
  std::optional<std::int64_t> seed;
  // The analysis shown (see RunSelection::analysis).
  std::int64_t analysis_id = 0;
  std::string analysis_name;
  AnalysisKind analysis_kind = AnalysisKind::kLive;
  std::string analysis_created_at_utc, analysis_settings_json;
  std::size_t analysis_count = 1;  // how many analyses the run has
  // Schema version 7: the run's identity and every file it read, as stored (none before version 7).
  std::string uuid, stand_host, cycler_serial;
  std::optional<std::int64_t> channel;
  std::vector<InputFile> inputs;
};

// How the mission ended, for the metrics: completed (profile done, no cut-off),
// cut off (a cut-off event), or unknown (aborted, failed, interrupted, running).
enum class MissionResult { kCompleted, kCutoff, kUnknown };
const char* to_string(MissionResult r);

struct SampleSeries {
  std::vector<double> time_s, string_voltage_v, battery_current_a, set_current_a, parasitic_resistance_ohm;
  // One series per pack in string order (at least two, as the report always
  // showed B1 and B2; a pack the string lacks is all NaN).
  std::vector<std::vector<double>> pack_voltage_v;
};

struct PackEstimates {
  int pack = 1;
  std::vector<double> time_s, soc, soc_std;
};

// The predictions used for the string: the rows with no pack when there are
// any, otherwise at each time the most pessimistic pack (lowest SOC at EOM).
struct PredictionSeries {
  std::vector<double> time_s, soc_eom_min, soc_eom_median, soc_eom_max, eod_min_s, eod_median_s, eod_max_s,
      probability_complete;
  std::vector<Verdict> verdict;
};

struct ParasiticSeries {
  std::vector<double> time_s, i_p_a, R_p_ohm, R_p_median_ohm;
  std::vector<int> episode;  // 1-based episode of the load each row belongs to; 0: not recorded
};

// One episode of a parasitic load in the shown analysis: a load that comes
// and goes is several, each with its own estimate.
struct ParasiticEpisodeSpan {
  int episode = 0;
  double first_time_s = 0, last_time_s = 0;
  std::optional<double> R_p_ohm;  // the episode's last median estimate
};

// Fig. 6: measured power V_string * i_battery, and the flight plan's median
// demand at the same times with its lower/upper fractions.
struct PowerSeries {
  std::vector<double> time_s, measured_w, measured_wh;
  std::vector<double> predicted_w, predicted_wh;  // empty when no flight plan
  double lower_fraction = 0.3, upper_fraction = 0.3;
  std::string flight_plan;  // the plan used, or why there is none
};

struct RunMetrics {
  MissionResult result = MissionResult::kUnknown;
  std::optional<EodMetrics> eod;  // for a cut-off run with predictions
  VerdictTally verdicts;          // for a run with a known result
  std::optional<double> first_unsafe_s;
};

struct RunData {
  RunInfo info;
  SampleSeries samples;
  std::vector<PackEstimates> estimates;
  PredictionSeries predictions;
  ParasiticSeries parasitic;
  std::vector<ParasiticEpisodeSpan> episodes;  // from the parasitic rows, in order
  std::vector<EventRow> events;  // the run's and the shown analysis's, in time order
  PowerSeries power;
  std::optional<double> cutoff_time_s, detection_time_s;
  RunMetrics metrics;
  std::size_t decimated_series = 0;  // how many series were reduced for size
};

struct ReportData {
  std::string db_path;
  std::optional<std::int64_t> campaign_id;
  std::string campaign_name;
  std::vector<RunData> runs;
  Calibration calibration;  // over every prediction of every run with a known result
  VerdictTally verdicts;
  MetricsOptions metrics_options;
  std::vector<std::string> warnings;
};

// Reads the selection. Throws InputError (exit 2 at the command line) for an
// unknown run or campaign, an empty campaign, or a run with no samples, naming
// the database and the run; store::StoreError when the file cannot be read.
ReportData load_report_data(const std::string& db_path, const RunSelection& selection,
                            const ReportOptions& options = {});
// The same through an open reader (either engine); db_path is the reader's path().
ReportData load_report_data(store::ResultsReader& reader, const RunSelection& selection,
                            const ReportOptions& options = {});

// Min/max decimation of series sharing one time axis to about max_points
// indices: the points are split into max_points / (2 + 2 * ys.size()) buckets and each
// keeps its first and last index and, for every series, the index of its lowest
// and highest value, so no peak is lost. Returns every index when the series
// is short enough. Exposed for tests.
std::vector<std::size_t> decimation_indices(const std::vector<const std::vector<double>*>& ys,
                                            std::size_t max_points);

}  // namespace hilstand::report
