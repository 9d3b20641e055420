#include "report/report_data.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <map>
#include <memory>

#include "common/error.h"
#include "demand/flight_plan.h"
#include "demand/power_demand.h"
#include "store/results_reader.h"
#include "store/schema.h"
#include "store/sqlite.h"

namespace hilstand::report {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double col(const store::Statement& s, int i) { return s.is_null(i) ? kNaN : s.column_double(i); }
std::optional<std::int64_t> col_int(const store::Statement& s, int i) {
  if (s.is_null(i)) return std::nullopt;
  return s.column_int(i);
}
std::string col_text(const store::Statement& s, int i) { return s.is_null(i) ? std::string() : s.column_text(i); }

RunInfo read_run_info(store::Database& db, std::int64_t run_id) {
  store::Statement s(db,
                     "SELECT r.id, r.campaign_id, r.campaign_position, r.experiment_name, r.experiment_path, "
                     "r.experiment_text, r.experiment_sha256, r.hilstand_version, r.stand_identity, "
                     "r.started_at_utc, r.ended_at_utc, r.outcome, r.reason, r.settings_json, r.seed, c.name "
                     "FROM runs r LEFT JOIN campaigns c ON c.id = r.campaign_id WHERE r.id = ?",
                     "reading the run");
  s.bind(1, run_id);
  if (!s.step()) {
    throw InputError(db.path(), 0,
                     fmt::format("there is no run {} in this database; `hilstand runs --db {}` lists the runs", run_id,
                                 db.path()));
  }
  RunInfo r;
  r.id = s.column_int(0);
  r.campaign_id = col_int(s, 1);
  r.campaign_position = col_int(s, 2);
  r.name = col_text(s, 3);
  r.experiment_path = col_text(s, 4);
  r.experiment_text = col_text(s, 5);
  r.experiment_sha256 = col_text(s, 6);
  r.hilstand_version = col_text(s, 7);
  r.stand_identity = col_text(s, 8);
  r.started_at_utc = col_text(s, 9);
  r.ended_at_utc = col_text(s, 10);
  r.outcome = col_text(s, 11);
  r.reason = col_text(s, 12);
  r.settings_json = col_text(s, 13);
  r.seed = col_int(s, 14);
  r.campaign_name = col_text(s, 15);
  return r;
}

SampleSeries read_samples(store::Database& db, std::int64_t run_id) {
  store::Statement s(db,
                     "SELECT time_s, pack1_voltage_v, pack2_voltage_v, string_voltage_v, "
                     "COALESCE(battery_current_a, cycler_current_a), set_current_a, parasitic_resistance_ohm "
                     "FROM samples WHERE run_id = ? ORDER BY time_s",
                     "reading the samples");
  s.bind(1, run_id);
  SampleSeries out;
  while (s.step()) {
    out.time_s.push_back(col(s, 0));
    out.pack1_voltage_v.push_back(col(s, 1));
    out.pack2_voltage_v.push_back(col(s, 2));
    out.string_voltage_v.push_back(col(s, 3));
    out.battery_current_a.push_back(col(s, 4));
    out.set_current_a.push_back(col(s, 5));
    out.parasitic_resistance_ohm.push_back(col(s, 6));
  }
  return out;
}

std::vector<PackEstimates> read_estimates(store::Database& db, std::int64_t analysis_id) {
  store::Statement s(db,
                     "SELECT pack, time_s, soc, soc_std FROM estimates WHERE analysis_id = ? ORDER BY pack, time_s",
                     "reading the estimates");
  s.bind(1, analysis_id);
  std::vector<PackEstimates> out;
  while (s.step()) {
    const int pack = static_cast<int>(s.column_int(0));
    if (out.empty() || out.back().pack != pack) out.push_back(PackEstimates{pack, {}, {}, {}});
    out.back().time_s.push_back(col(s, 1));
    out.back().soc.push_back(col(s, 2));
    out.back().soc_std.push_back(col(s, 3));
  }
  return out;
}

PredictionSeries read_predictions(store::Database& db, std::int64_t analysis_id) {
  store::Statement s(db,
                     "SELECT time_s, pack, soc_eom_min, soc_eom_median, soc_eom_max, eod_time_min_s, "
                     "eod_time_median_s, eod_time_max_s, verdict, probability_complete "
                     "FROM predictions WHERE analysis_id = ? ORDER BY time_s, pack",
                     "reading the predictions");
  s.bind(1, analysis_id);
  struct Row {
    double t;
    bool string_level;
    double v[6];
    std::string verdict;
    double p;
  };
  std::vector<Row> rows;
  bool any_string_level = false;
  while (s.step()) {
    Row r{col(s, 0), s.is_null(1), {col(s, 2), col(s, 3), col(s, 4), col(s, 5), col(s, 6), col(s, 7)},
          col_text(s, 8), col(s, 9)};
    any_string_level = any_string_level || r.string_level;
    rows.push_back(std::move(r));
  }
  PredictionSeries out;
  auto push = [&](const Row& r) {
    out.time_s.push_back(r.t);
    out.soc_eom_min.push_back(r.v[0]);
    out.soc_eom_median.push_back(r.v[1]);
    out.soc_eom_max.push_back(r.v[2]);
    out.eod_min_s.push_back(r.v[3]);
    out.eod_median_s.push_back(r.v[4]);
    out.eod_max_s.push_back(r.v[5]);
    out.verdict.push_back(r.verdict);
    out.probability_complete.push_back(r.p);
  };
  for (std::size_t i = 0; i < rows.size();) {
    std::size_t j = i;
    const Row* pick = nullptr;
    for (; j < rows.size() && rows[j].t == rows[i].t; ++j) {
      const Row& r = rows[j];
      if (any_string_level) {
        if (r.string_level) pick = &r;
      } else if (pick == nullptr || r.v[1] < pick->v[1]) {
        pick = &r;  // the pack that runs out first decides
      }
    }
    if (pick != nullptr) push(*pick);
    i = j;
  }
  return out;
}

ParasiticSeries read_parasitic(store::Database& db, std::int64_t analysis_id) {
  store::Statement s(db,
                     "SELECT time_s, i_p_a, R_p_ohm, R_p_median_ohm, episode FROM parasitic_estimates WHERE analysis_id = ? "
                     "ORDER BY time_s",
                     "reading the parasitic estimates");
  s.bind(1, analysis_id);
  ParasiticSeries out;
  while (s.step()) {
    out.time_s.push_back(col(s, 0));
    out.i_p_a.push_back(col(s, 1));
    out.R_p_ohm.push_back(col(s, 2));
    out.R_p_median_ohm.push_back(col(s, 3));
    out.episode.push_back(s.is_null(4) ? 0 : static_cast<int>(s.column_int(4)));
  }
  return out;
}

// The episodes of the rows, in time order: a new one wherever the episode
// number changes. Rows without a number (an analysis from before episodes were
// recorded) are one episode from the first row with an estimate.
std::vector<ParasiticEpisodeSpan> parasitic_episodes(const ParasiticSeries& q) {
  std::vector<ParasiticEpisodeSpan> out;
  for (std::size_t k = 0; k < q.time_s.size(); ++k) {
    const bool estimated = std::isfinite(q.R_p_median_ohm[k]);
    if (q.episode[k] == 0 && !estimated && (out.empty() || out.back().episode != 0)) continue;
    if (out.empty() || q.episode[k] != out.back().episode) out.push_back({q.episode[k], q.time_s[k], q.time_s[k], std::nullopt});
    out.back().last_time_s = q.time_s[k];
    if (estimated) out.back().R_p_ohm = q.R_p_median_ohm[k];
  }
  for (auto& e : out) {
    if (e.episode == 0) e.episode = 1;
  }
  return out;
}

// The run's own events and the shown analysis's (its detections).
std::vector<EventEntry> read_events(store::Database& db, std::int64_t run_id, std::int64_t analysis_id) {
  store::Statement s(db,
                     "SELECT time_s, kind, detail FROM events WHERE run_id = ? "
                     "AND (analysis_id IS NULL OR analysis_id = ?) ORDER BY time_s, rowid",
                     "reading the events");
  s.bind(1, run_id).bind(2, analysis_id);
  std::vector<EventEntry> out;
  while (s.step()) out.push_back({col(s, 0), col_text(s, 1), col_text(s, 2)});
  return out;
}

// The "flight_plan" entry anywhere in the run's settings: a path, or an object
// with "path" or "file"; or the runner's "flight_plan_path".
std::optional<std::string> find_flight_plan(const nlohmann::json& j) {
  if (j.is_object()) {
    if (auto it = j.find("flight_plan_path"); it != j.end() && it->is_string()) return it->get<std::string>();
    if (auto it = j.find("flight_plan"); it != j.end()) {
      if (it->is_string()) return it->get<std::string>();
      if (it->is_object()) {
        for (const char* key : {"path", "file"}) {
          if (auto p = it->find(key); p != it->end() && p->is_string()) return p->get<std::string>();
        }
      }
    }
    for (const auto& [key, value] : j.items()) {
      if (auto found = find_flight_plan(value)) return found;
    }
  } else if (j.is_array()) {
    for (const auto& value : j) {
      if (auto found = find_flight_plan(value)) return found;
    }
  }
  return std::nullopt;
}

std::optional<std::string> resolve_plan_path(const RunInfo& info) {
  nlohmann::json settings = nlohmann::json::parse(info.settings_json, nullptr, /*allow_exceptions=*/false);
  if (settings.is_discarded()) return std::nullopt;
  auto plan = find_flight_plan(settings);
  if (!plan) return std::nullopt;
  namespace fs = std::filesystem;
  fs::path p(*plan);
  if (p.is_relative() && !info.experiment_path.empty()) {
    const fs::path beside = fs::path(info.experiment_path).parent_path() / p;
    if (fs::exists(beside)) return beside.string();
  }
  return p.string();
}

// Cumulative energy in Wh of a zero-order-held power series.
std::vector<double> cumulative_wh(const std::vector<double>& time_s, const std::vector<double>& power_w) {
  std::vector<double> wh(time_s.size(), kNaN);
  double sum_j = 0;
  for (std::size_t k = 0; k < time_s.size(); ++k) {
    if (k > 0 && std::isfinite(power_w[k - 1])) sum_j += power_w[k - 1] * (time_s[k] - time_s[k - 1]);
    wh[k] = sum_j / 3600.0;
  }
  return wh;
}

class PlanCache {
 public:
  const PowerDemand* get(const std::string& path, std::string& why_not) {
    if (auto it = cache_.find(path); it != cache_.end()) {
      why_not = it->second.second;
      return it->second.first.get();
    }
    std::unique_ptr<PowerDemand> demand;
    std::string error;
    try {
      demand = std::make_unique<PowerDemand>(sample_power_demand(load_flight_plan(path), BatteryStringId::kB12));
    } catch (const std::exception& e) {
      error = e.what();
    }
    auto& slot = cache_[path];
    slot = {std::move(demand), error};
    why_not = error;
    return slot.first.get();
  }

 private:
  std::map<std::string, std::pair<std::unique_ptr<PowerDemand>, std::string>> cache_;
};

PowerSeries power_series(const RunData& run, const ReportOptions& options, PlanCache& plans,
                         std::vector<std::string>& warnings) {
  PowerSeries p;
  const auto& s = run.samples;
  p.time_s = s.time_s;
  p.measured_w.resize(s.time_s.size());
  for (std::size_t k = 0; k < s.time_s.size(); ++k) p.measured_w[k] = s.string_voltage_v[k] * s.battery_current_a[k];
  p.measured_wh = cumulative_wh(p.time_s, p.measured_w);

  std::optional<std::string> plan_path;
  if (!options.flight_plan_path.empty()) {
    plan_path = options.flight_plan_path;
  } else {
    plan_path = resolve_plan_path(run.info);
  }
  if (!plan_path) {
    p.flight_plan = "none recorded in the run's settings (give one with --flight-plan)";
    return p;
  }
  std::string why_not;
  const PowerDemand* demand = plans.get(*plan_path, why_not);
  if (demand == nullptr) {
    p.flight_plan = fmt::format("{} could not be read: {}", *plan_path, why_not);
    warnings.push_back(fmt::format("run {}: flight plan {}", run.info.id, p.flight_plan));
    return p;
  }
  p.flight_plan = *plan_path;
  p.lower_fraction = demand->lower_fraction();
  p.upper_fraction = demand->upper_fraction();
  p.predicted_w.resize(p.time_s.size());
  for (std::size_t k = 0; k < p.time_s.size(); ++k) {
    p.predicted_w[k] = p.time_s[k] <= demand->end_s() + 1e-9 ? demand->power_at_w(p.time_s[k]) : kNaN;
  }
  p.predicted_wh = cumulative_wh(p.time_s, p.predicted_w);
  return p;
}

RunMetrics run_metrics(const RunData& run, const MetricsOptions& options) {
  RunMetrics m;
  if (run.cutoff_time_s) {
    m.result = MissionResult::kCutoff;
  } else if (run.info.outcome == "completed") {
    m.result = MissionResult::kCompleted;
  }
  const auto& p = run.predictions;
  for (std::size_t i = 0; i < p.time_s.size(); ++i) {
    if (p.verdict[i] == "unsafe") {
      m.first_unsafe_s = p.time_s[i];
      break;
    }
  }
  if (m.result == MissionResult::kUnknown) return m;
  m.verdicts = tally_verdicts(p.verdict, m.result == MissionResult::kCompleted);
  if (m.result == MissionResult::kCutoff) {
    std::vector<EodPrediction> eod;
    for (std::size_t i = 0; i < p.time_s.size(); ++i) {
      eod.push_back({p.time_s[i], p.eod_min_s[i], p.eod_median_s[i], p.eod_max_s[i]});
    }
    m.eod = eod_metrics(eod, *run.cutoff_time_s, options);
  }
  return m;
}

template <typename Series>
void keep(std::vector<Series>& v, const std::vector<std::size_t>& idx) {
  std::vector<Series> out;
  out.reserve(idx.size());
  for (auto i : idx) out.push_back(v[i]);
  v = std::move(out);
}

void decimate(RunData& run, std::size_t max_points) {
  auto& s = run.samples;
  if (s.time_s.size() > max_points) {
    const auto idx = decimation_indices(
        {&s.pack1_voltage_v, &s.pack2_voltage_v, &s.battery_current_a, &run.power.measured_w}, max_points);
    for (auto* v : {&s.time_s, &s.pack1_voltage_v, &s.pack2_voltage_v, &s.string_voltage_v, &s.battery_current_a,
                    &s.set_current_a, &s.parasitic_resistance_ohm}) {
      keep(*v, idx);
    }
    auto& p = run.power;
    for (auto* v : {&p.time_s, &p.measured_w, &p.measured_wh, &p.predicted_w, &p.predicted_wh}) {
      if (!v->empty()) keep(*v, idx);
    }
    run.decimated_series += 2;
  }
  for (auto& e : run.estimates) {
    if (e.time_s.size() <= max_points) continue;
    const auto idx = decimation_indices({&e.soc, &e.soc_std}, max_points);
    keep(e.time_s, idx);
    keep(e.soc, idx);
    keep(e.soc_std, idx);
    ++run.decimated_series;
  }
  auto& q = run.parasitic;
  if (q.time_s.size() > max_points) {
    const auto idx = decimation_indices({&q.i_p_a, &q.R_p_ohm, &q.R_p_median_ohm}, max_points);
    for (auto* v : {&q.time_s, &q.i_p_a, &q.R_p_ohm, &q.R_p_median_ohm}) keep(*v, idx);
    keep(q.episode, idx);
    ++run.decimated_series;
  }
}

}  // namespace

const char* to_string(MissionResult r) {
  switch (r) {
    case MissionResult::kCompleted: return "completed";
    case MissionResult::kCutoff: return "cut-off";
    case MissionResult::kUnknown: break;
  }
  return "unknown";
}

std::vector<std::size_t> decimation_indices(const std::vector<const std::vector<double>*>& ys,
                                            std::size_t max_points) {
  const std::size_t n = ys.empty() ? 0 : ys.front()->size();
  std::vector<std::size_t> idx;
  const std::size_t per_bucket = 2 + 2 * ys.size();
  const std::size_t buckets = std::max<std::size_t>(1, max_points / per_bucket);
  if (n <= max_points || n <= buckets) {
    idx.resize(n);
    for (std::size_t i = 0; i < n; ++i) idx[i] = i;
    return idx;
  }
  for (std::size_t b = 0; b < buckets; ++b) {
    const std::size_t lo = b * n / buckets, hi = (b + 1) * n / buckets;  // [lo, hi)
    if (lo >= hi) continue;
    const std::size_t first = idx.size();
    idx.push_back(lo);
    for (const auto* y : ys) {
      std::size_t imin = lo, imax = lo;
      for (std::size_t i = lo; i < hi; ++i) {
        const double v = (*y)[i];
        if (!std::isfinite(v)) continue;
        if (!std::isfinite((*y)[imin]) || v < (*y)[imin]) imin = i;
        if (!std::isfinite((*y)[imax]) || v > (*y)[imax]) imax = i;
      }
      idx.push_back(imin);
      idx.push_back(imax);
    }
    idx.push_back(hi - 1);
    std::sort(idx.begin() + static_cast<std::ptrdiff_t>(first), idx.end());
    idx.erase(std::unique(idx.begin() + static_cast<std::ptrdiff_t>(first), idx.end()), idx.end());
  }
  return idx;
}

ReportData load_report_data(const std::string& db_path, const RunSelection& selection, const ReportOptions& options) {
  if (!std::filesystem::exists(db_path)) {
    throw InputError(db_path, 0, "no such results database; give the file a run wrote with --db");
  }
  const std::unique_ptr<store::Database> db_owner = store::open_for_reading(db_path);
  store::Database& db = *db_owner;

  ReportData data;
  data.db_path = db_path;
  data.metrics_options = options.metrics;
  std::vector<std::int64_t> ids = selection.run_ids;
  if (selection.campaign_id) {
    data.campaign_id = selection.campaign_id;
    store::Statement c(db, "SELECT name FROM campaigns WHERE id = ?", "reading the campaign");
    c.bind(1, *selection.campaign_id);
    if (!c.step()) {
      throw InputError(db_path, 0,
                       fmt::format("there is no campaign {} in this database; "
                                   "`hilstand query \"SELECT id, name FROM campaigns\" --db {}` lists them",
                                   *selection.campaign_id, db_path));
    }
    data.campaign_name = col_text(c, 0);
    store::Statement r(db, "SELECT id FROM runs WHERE campaign_id = ? ORDER BY campaign_position, id",
                       "reading the campaign's runs");
    r.bind(1, *selection.campaign_id);
    while (r.step()) ids.push_back(r.column_int(0));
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
    run.info = read_run_info(db, id);
    run.samples = read_samples(db, id);
    if (run.samples.time_s.empty()) {
      throw InputError(db_path, 0,
                       fmt::format("run {} ({}, {}) has no samples: there is nothing to report", id, run.info.name,
                                   run.info.outcome));
    }
    const store::AnalysisSummary analysis = store::find_analysis(db, id, selection.analysis);
    run.info.analysis_id = analysis.id;
    run.info.analysis_name = analysis.name;
    run.info.analysis_kind = analysis.kind;
    run.info.analysis_created_at_utc = analysis.created_at_utc;
    run.info.analysis_settings_json = analysis.settings_json;
    run.info.analysis_count = store::list_analyses(db, id).size();
    run.estimates = read_estimates(db, analysis.id);
    run.predictions = read_predictions(db, analysis.id);
    run.parasitic = read_parasitic(db, analysis.id);
    run.episodes = parasitic_episodes(run.parasitic);
    run.events = read_events(db, id, analysis.id);
    for (const auto& e : run.events) {
      if (e.kind == "cutoff" && !run.cutoff_time_s) run.cutoff_time_s = e.time_s;
      if (e.kind == "detection" && !run.detection_time_s) run.detection_time_s = e.time_s;
    }
    if (run.detection_time_s) {
      // Figs. 7-8 show R_p from detection on; before it the ratio V / i_p of a near-zero current is noise.
      auto& q = run.parasitic;
      for (std::size_t k = 0; k < q.time_s.size(); ++k) {
        if (q.time_s[k] < *run.detection_time_s) q.R_p_ohm[k] = q.R_p_median_ohm[k] = kNaN;
      }
    }
    run.power = power_series(run, options, plans, data.warnings);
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
