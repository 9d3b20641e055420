// load_report_data: assembles the report of the selected runs from the parts
// (run_rows: reading, run_power and plan_power: Fig. 6, run_metrics,
// decimation), and the campaign's pooled verdicts and calibration.

#include "report/report_data.h"

#include <fmt/format.h>

#include <filesystem>
#include <limits>

#include "common/error.h"
#include "report/decimation.h"
#include "report/plan_power.h"
#include "report/run_metrics.h"
#include "report/run_power.h"
#include "report/run_rows.h"
#include "store/results_reader.h"

namespace hilstand::report {

ReportData load_report_data(const std::string& db_path, const RunSelection& selection, const ReportOptions& options) {
  if (!std::filesystem::exists(db_path)) {
    throw InputError(db_path, 0, "no such results database; give the file a run wrote with --db");
  }
  store::ResultsReader reader(db_path);
  return load_report_data(reader, selection, options);
}

ReportData load_report_data(store::ResultsReader& reader, const RunSelection& selection, const ReportOptions& options) {
  const std::string& db_path = reader.path();
  ReportData data;
  data.db_path = db_path;
  data.metrics_options = options.metrics;
  std::vector<std::int64_t> ids = selection.run_ids;
  if (selection.campaign_id) {
    data.campaign_id = selection.campaign_id;
    const store::CampaignRecord campaign = reader.campaign(*selection.campaign_id);
    data.campaign_name = campaign.name;
    ids.insert(ids.end(), campaign.run_ids.begin(), campaign.run_ids.end());
    if (ids.empty()) {
      throw InputError(db_path, 0, fmt::format("campaign {} ({}) has no runs yet", *selection.campaign_id,
                                               data.campaign_name));
    }
  }
  if (ids.empty()) throw InputError(db_path, 0, "no run selected: name one or more runs, or --campaign ID");

  PlanCache plans;
  std::vector<ProbabilityForecast> forecasts;
  for (const auto id : ids) {
    RunData run;
    run.info = read_run_info(reader, id);
    run.samples = read_samples(reader, id);
    if (run.samples.time_s.empty()) {
      throw InputError(db_path, 0,
                       fmt::format("run {} ({}, {}) has no samples: there is nothing to report", id, run.info.name,
                                   to_string(run.info.outcome)));
    }
    const store::AnalysisSummary analysis = reader.find_analysis(id, selection.analysis);
    run.info.analysis_id = analysis.id;
    run.info.analysis_name = analysis.name;
    run.info.analysis_kind = analysis.kind;
    run.info.analysis_created_at_utc = analysis.created_at_utc;
    run.info.analysis_settings_json = analysis.settings_json;
    run.info.analysis_count = reader.list_analyses(id).size();
    run.estimates = read_estimates(reader, analysis.id);
    run.predictions = read_predictions(reader, analysis.id);
    run.parasitic = read_parasitic(reader, analysis.id);
    run.episodes = parasitic_episodes(run.parasitic);
    run.events = reader.events(id, analysis.id);
    for (const auto& e : run.events) {
      if (e.kind == EventKind::kCutoff && !run.cutoff_time_s) run.cutoff_time_s = e.time_s;
      if (e.kind == EventKind::kDetection && !run.detection_time_s) run.detection_time_s = e.time_s;
    }
    if (run.detection_time_s) {
      // Figs. 7-8 show R_p from detection on; before it the ratio V / i_p of a near-zero current is noise.
      auto& q = run.parasitic;
      for (std::size_t k = 0; k < q.time_s.size(); ++k) {
        if (q.time_s[k] < *run.detection_time_s) {
          q.R_p_ohm[k] = q.R_p_median_ohm[k] = std::numeric_limits<double>::quiet_NaN();
        }
      }
    }
    run.power = measured_power(run.samples);
    const PowerDemand* demand = add_predicted_power(run.power, run.info, options, plans, data.warnings);
    if (demand != nullptr && run.info.outcome == RunOutcome::kCompleted && !run.cutoff_time_s) {
      // A run that replayed its whole profile (no cut-off ended it), set against
      // the plan it was predicted with; the length within the spacing of its predictions.
      double interval_s = 30;
      const auto& pt = run.predictions.time_s;
      if (pt.size() >= 2) interval_s = (pt.back() - pt.front()) / static_cast<double>(pt.size() - 1);
      for (const auto& w : replay_against_demand(replayed_load(run.samples), *demand, interval_s)) {
        data.warnings.push_back(fmt::format("run {} ({}): {}", id, run.info.name, w));
      }
    }
    run.metrics = run_metrics(run, options.metrics);
    if (run.metrics.result != MissionResult::kUnknown) {
      const bool completed = run.metrics.result == MissionResult::kCompleted;
      for (double p : run.predictions.probability_complete) forecasts.push_back({p, completed});
      data.verdicts.right += run.metrics.verdicts.right;
      data.verdicts.wrong += run.metrics.verdicts.wrong;
      data.verdicts.undecided += run.metrics.verdicts.undecided;
    }
    decimate(run, options.max_points_per_series);
    if (run.decimated_series > 0) {
      data.warnings.push_back(fmt::format("run {}: {} series reduced to about {} points by min/max decimation", id,
                                          run.decimated_series, options.max_points_per_series));
    }
    if (data.campaign_name.empty() && !run.info.campaign_name.empty() && ids.size() == 1) {
      data.campaign_name = run.info.campaign_name;
    }
    data.runs.push_back(std::move(run));
  }
  data.calibration = calibration(forecasts, 5);
  return data;
}

}  // namespace hilstand::report
