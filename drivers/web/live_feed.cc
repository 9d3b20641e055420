#include "web/live_feed.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <cmath>
#include <limits>

#include "report/plan_power.h"
#include "report/run_rows.h"
#include "store/results_store.h"

namespace hilstand::web {

using nlohmann::json;

namespace {

// Rounded as the report rounds them (finer than any instrument of the stand);
// NaN is null.
json rounded(double x, int decimals) {
  if (!std::isfinite(x)) return nullptr;
  const double scale = std::pow(10.0, decimals);
  return std::round(x * scale) / scale;
}

// Kinds the overview lists as alarms.
bool is_alarm(EventKind k) {
  return k == EventKind::kError || k == EventKind::kCutoff || k == EventKind::kThrottleRejection ||
         k == EventKind::kReconnect;
}

json event_json(const EventRow& e) {
  return {{"t", rounded(e.time_s, 3)}, {"kind", std::string(to_string(e.kind))}, {"detail", e.detail}};
}

}  // namespace

// One run's rows as read so far, and how many of each the last poll turned into JSON.
struct LiveFeed::Model {
  store::RunStatus status;
  std::size_t packs = 2;  // voltage series shown: the highest pack any sample has, at least 2
  std::vector<SampleRow> samples;
  std::vector<double> plan_w;  // the flight plan's median power at each sample time (NaN without a plan)
  std::vector<EstimateRow> estimates;
  std::vector<PredictionRow> predictions;  // the string's (pack NULL), which the live analysis writes
  std::vector<ParasiticRow> parasitic;
  std::vector<EventRow> events;
  const PowerDemand* demand = nullptr;  // owned by Plans
  std::string plan;                     // the plan used, or why there is none
  double lower_fraction = 0.3, upper_fraction = 0.3;

  struct Sizes {
    std::size_t samples = 0, estimates = 0, predictions = 0, parasitic = 0, events = 0;
  };
  Sizes sent;  // rows already in a poll's JSON

  Sizes sizes() const { return {samples.size(), estimates.size(), predictions.size(), parasitic.size(), events.size()}; }

  void add(const SampleRow& s) {
    samples.push_back(s);
    for (std::size_t k = packs; k < s.pack_voltage_v.size(); ++k) {
      if (std::isfinite(s.pack_voltage_v[k])) packs = k + 1;
    }
    plan_w.push_back(demand && s.time_s <= demand->end_s() + 1e-9 ? demand->power_at_w(s.time_s)
                                                                   : std::numeric_limits<double>::quiet_NaN());
  }
  void add(const PredictionRow& p) {
    if (!p.pack) predictions.push_back(p);
  }

  // The rows [from, now) of every table, columnar as the report embeds them.
  json rows_json(const Sizes& from) const {
    json j = {{"run", status.id}};
    json t = json::array(), i = json::array(), rp = json::array(), w = json::array(), wp = json::array();
    std::vector<json> v(packs, json::array());
    for (std::size_t k = from.samples; k < samples.size(); ++k) {
      const auto& s = samples[k];
      t.push_back(rounded(s.time_s, 3));
      for (std::size_t p = 0; p < packs; ++p) v[p].push_back(rounded(s.pack_voltage_v[p], 4));
      const double current = std::isfinite(s.battery_current_a) ? s.battery_current_a : s.cycler_current_a;
      i.push_back(rounded(current, 4));
      rp.push_back(rounded(s.parasitic_resistance_ohm, 4));
      w.push_back(rounded(s.string_voltage_v * current, 3));
      wp.push_back(rounded(plan_w[k], 3));
    }
    json samples_j = {{"t", t}, {"i", i}, {"rp", rp}, {"w", w}, {"wp", wp}};
    for (std::size_t p = 0; p < packs; ++p) samples_j[fmt::format("v{}", p + 1)] = v[p];
    j["samples"] = samples_j;

    std::map<int, json> by_pack;
    for (std::size_t k = from.estimates; k < estimates.size(); ++k) {
      const auto& e = estimates[k];
      auto& pj = by_pack[e.pack];
      if (pj.is_null()) pj = {{"pack", e.pack}, {"t", json::array()}, {"soc", json::array()}, {"std", json::array()}};
      pj["t"].push_back(rounded(e.time_s, 3));
      pj["soc"].push_back(rounded(e.soc, 6));
      pj["std"].push_back(rounded(e.soc_std, 6));
    }
    json est = json::array();
    for (auto& [pack, pj] : by_pack) est.push_back(std::move(pj));
    j["estimates"] = est;

    json pt = json::array(), smin = json::array(), smed = json::array(), smax = json::array(), emin = json::array(),
         emed = json::array(), emax = json::array(), pc = json::array(), verdict = json::array();
    for (std::size_t k = from.predictions; k < predictions.size(); ++k) {
      const auto& p = predictions[k];
      pt.push_back(rounded(p.time_s, 3));
      smin.push_back(rounded(p.soc_eom_min, 6));
      smed.push_back(rounded(p.soc_eom_median, 6));
      smax.push_back(rounded(p.soc_eom_max, 6));
      emin.push_back(rounded(p.eod_time_min_s, 3));
      emed.push_back(rounded(p.eod_time_median_s, 3));
      emax.push_back(rounded(p.eod_time_max_s, 3));
      pc.push_back(rounded(p.probability_complete, 6));
      verdict.push_back(std::string(to_string(p.verdict)));
    }
    j["predictions"] = {{"t", pt},          {"soc_min", smin}, {"soc_med", smed}, {"soc_max", smax}, {"eod_min", emin},
                        {"eod_med", emed}, {"eod_max", emax}, {"p", pc},         {"verdict", verdict}};

    json qt = json::array(), ip = json::array(), r = json::array(), rmed = json::array(), ep = json::array();
    for (std::size_t k = from.parasitic; k < parasitic.size(); ++k) {
      const auto& q = parasitic[k];
      qt.push_back(rounded(q.time_s, 3));
      ip.push_back(rounded(q.i_p_a, 4));
      r.push_back(rounded(q.R_p_ohm, 5));
      rmed.push_back(rounded(q.R_p_median_ohm, 5));
      ep.push_back(q.episode);
    }
    j["parasitic"] = {{"t", qt}, {"i_p", ip}, {"r_p", r}, {"r_p_med", rmed}, {"episode", ep}};

    json ev = json::array();
    for (std::size_t k = from.events; k < events.size(); ++k) ev.push_back(event_json(events[k]));
    j["events"] = ev;
    return j;
  }

  // The overview's line of this run; `state` is the outcome as shown.
  json overview_json(const std::string& state) const {
    json j;
    if (!samples.empty()) {
      const auto& s = samples.back();
      j["elapsed_s"] = rounded(s.time_s, 1);
      if (std::isfinite(status.profile_end_s)) j["remaining_s"] = rounded(std::max(0.0, status.profile_end_s - s.time_s), 1);
      json v = json::array();
      for (std::size_t p = 0; p < packs; ++p) v.push_back(rounded(s.pack_voltage_v[p], 3));
      j["pack_v"] = v;
      j["relay_closed"] = s.relay_closed;
      j["rp_connected_ohm"] = rounded(s.parasitic_resistance_ohm, 3);
    }
    j["samples"] = samples.size();
    if (!predictions.empty()) {
      const auto& p = predictions.back();
      j["verdict"] = std::string(to_string(p.verdict));
      j["p_complete"] = rounded(p.probability_complete, 4);
      j["prediction_t"] = rounded(p.time_s, 1);
      j["soc_eom"] = {rounded(p.soc_eom_min, 4), rounded(p.soc_eom_median, 4), rounded(p.soc_eom_max, 4)};
      j["eod_median_s"] = rounded(p.eod_time_median_s, 1);
    }
    // The live analysis writes a parasitic row at every sample while it sees a load.
    const bool detected = state == "running" && !parasitic.empty() && !samples.empty() &&
                          parasitic.back().time_s >= samples.back().time_s - 1.0;
    j["detected"] = detected;
    if (!parasitic.empty()) {
      j["rp_estimate_ohm"] = rounded(parasitic.back().R_p_median_ohm, 3);
      j["rp_episode"] = parasitic.back().episode;
    }
    json alarms = json::array();
    int alarm_count = 0;
    for (const auto& e : events) {
      if (e.kind == EventKind::kDetection && !j.contains("detection_t")) j["detection_t"] = rounded(e.time_s, 1);
      if (is_alarm(e.kind)) ++alarm_count;
    }
    for (auto it = events.rbegin(); it != events.rend() && alarms.size() < 3; ++it) {
      if (is_alarm(it->kind)) alarms.push_back(event_json(*it));
    }
    j["alarm_count"] = alarm_count;
    j["alarms"] = alarms;
    if (!events.empty()) j["last_event"] = event_json(events.back());
    return j;
  }
};

// Each flight plan read once (report::PlanCache), for the ±30 % demand.
struct LiveFeed::Plans {
  report::PlanCache cache;
};

LiveFeed::LiveFeed(const std::string& db_path, FeedOptions options)
    : db_path_(db_path),
      options_(std::move(options)),
      reader_(std::make_unique<store::ResultsReader>(db_path)),
      plans_(std::make_unique<Plans>()) {
  marks_ = reader_->last_marks();
  refresh_runs();
  last_overview_ = overview_json();
}

LiveFeed::~LiveFeed() = default;

void LiveFeed::refresh_runs() {
  runs_ = reader_->run_statuses();
  const bool any_running = std::any_of(runs_.begin(), runs_.end(), [](const store::RunStatus& r) {
    return r.outcome == RunOutcome::kRunning;
  });
  writer_active_ = any_running && store::writer_active(db_path_);
  const auto ended = static_cast<std::size_t>(std::count_if(runs_.begin(), runs_.end(), [](const store::RunStatus& r) {
    return r.outcome != RunOutcome::kRunning;
  }));
  if (ended != summarised_ended_) {
    summaries_.clear();
    for (auto& s : reader_->list_runs()) summaries_.emplace(s.id, std::move(s));
    summarised_ended_ = ended;
  }
  for (const auto& r : runs_) {
    auto it = models_.find(r.id);
    if (it != models_.end()) {
      it->second->status = r;
    } else if (r.outcome == RunOutcome::kRunning && writer_active_) {
      load(r);
    }
  }
}

LiveFeed::Model& LiveFeed::load(const store::RunStatus& status) {
  auto model = std::make_unique<Model>();
  model->status = status;
  try {
    const report::RunInfo info = report::read_run_info(*reader_, status.id);
    report::PowerSeries power;
    std::vector<std::string> warnings;
    model->demand = report::add_predicted_power(power, info, report::ReportOptions{}, plans_->cache, warnings);
    model->plan = power.flight_plan;
    model->lower_fraction = power.lower_fraction;
    model->upper_fraction = power.upper_fraction;
  } catch (const std::exception& e) {
    model->plan = fmt::format("could not be read: {}", e.what());
  }
  // Everything up to what the polls have read; the polls bring the rest.
  store::FollowedRows rows = reader_->run_rows_upto(status.id, marks_);
  for (const auto& s : rows.samples) model->add(s.row);
  for (const auto& e : rows.estimates) model->estimates.push_back(e.row);
  for (const auto& p : rows.predictions) model->add(p.row);
  for (const auto& q : rows.parasitic) model->parasitic.push_back(q.row);
  for (const auto& e : rows.events) model->events.push_back(e.row);
  model->sent = model->sizes();
  return *(models_[status.id] = std::move(model));
}

void LiveFeed::apply(store::FollowedRows&& rows, std::map<std::int64_t, bool>& touched) {
  // Rows of a run without a model are left: a model, when made, reads its
  // run's rows up to the marks, these included.
  auto model = [&](std::int64_t id) -> Model* {
    auto it = models_.find(id);
    if (it == models_.end()) return nullptr;
    touched[id] = true;
    return it->second.get();
  };
  for (const auto& s : rows.samples) {
    if (Model* m = model(s.run_id)) m->add(s.row);
  }
  for (const auto& e : rows.estimates) {
    if (Model* m = model(e.run_id)) m->estimates.push_back(e.row);
  }
  for (const auto& p : rows.predictions) {
    if (Model* m = model(p.run_id)) m->add(p.row);
  }
  for (const auto& q : rows.parasitic) {
    if (Model* m = model(q.run_id)) m->parasitic.push_back(q.row);
  }
  for (const auto& e : rows.events) {
    if (Model* m = model(e.run_id)) m->events.push_back(e.row);
  }
}

FeedUpdate LiveFeed::poll(const std::function<bool(std::int64_t)>& wanted) {
  FeedUpdate out;
  std::map<std::int64_t, bool> touched;
  // Rows first, then the runs: a run that ended between the two shows its
  // last rows with its end. One that began between them is loaded with
  // its rows up to the marks.
  store::FollowedRows rows = reader_->rows_after(marks_, options_.max_rows_per_poll);
  apply(std::move(rows), touched);
  refresh_runs();
  for (const auto& [id, _] : touched) {
    Model& m = *models_.at(id);
    const Model::Sizes now = m.sizes();
    if (!wanted || wanted(id)) out.rows.emplace_back(id, m.rows_json(m.sent).dump());
    m.sent = now;
  }
  std::string overview = overview_json();
  if (overview != last_overview_) {
    last_overview_ = overview;
    out.overview = std::move(overview);
  }
  return out;
}

std::optional<RunOutcome> LiveFeed::state(std::int64_t run_id) const {
  for (const auto& r : runs_) {
    if (r.id != run_id) continue;
    if (r.outcome == RunOutcome::kRunning && !writer_active_) return RunOutcome::kInterrupted;
    return r.outcome;
  }
  return std::nullopt;
}

std::string LiveFeed::overview_json() const {
  json runs = json::array();
  std::size_t ended = 0;
  for (const auto& r : runs_) ended += r.outcome != RunOutcome::kRunning;
  std::size_t skip = ended > options_.max_finished_runs ? ended - options_.max_finished_runs : 0;
  for (const auto& r : runs_) {
    const std::string state(to_string(*this->state(r.id)));
    if (r.outcome != RunOutcome::kRunning && skip > 0) {
      --skip;
      continue;
    }
    json j;
    auto it = models_.find(r.id);
    if (it != models_.end()) {
      j = it->second->overview_json(state);
    } else if (auto s = summaries_.find(r.id); s != summaries_.end()) {
      const auto& sum = s->second;
      if (sum.duration_s) j["elapsed_s"] = rounded(*sum.duration_s, 1);
      j["samples"] = sum.sample_count;
      if (sum.rp_estimate_ohm) j["rp_estimate_ohm"] = rounded(*sum.rp_estimate_ohm, 3);
      if (sum.first_unsafe_time_s) j["first_unsafe_s"] = rounded(*sum.first_unsafe_time_s, 1);
      if (sum.first_detection_time_s) j["detection_t"] = rounded(*sum.first_detection_time_s, 1);
      j["rp_episode"] = sum.rp_episodes.size();
    }
    j["id"] = r.id;
    j["name"] = r.name;
    j["state"] = state;
    j["reason"] = r.reason;
    j["campaign_id"] = r.campaign_id ? json(*r.campaign_id) : json(nullptr);
    j["started_at_utc"] = r.started_at_utc;
    j["ended_at_utc"] = r.ended_at_utc ? json(*r.ended_at_utc) : json(nullptr);
    j["profile_end_s"] = rounded(r.profile_end_s, 1);
    runs.push_back(std::move(j));
  }
  return json{{"db", db_path_}, {"served_by", options_.served_by}, {"can_stop", options_.can_stop}, {"runs", runs}}
      .dump();
}

std::optional<std::string> LiveFeed::run_json(std::int64_t run_id) {
  auto it = models_.find(run_id);
  Model* m = it == models_.end() ? nullptr : it->second.get();
  if (!m) {
    auto r = std::find_if(runs_.begin(), runs_.end(), [&](const store::RunStatus& s) { return s.id == run_id; });
    if (r == runs_.end()) return std::nullopt;
    m = &load(*r);
  }
  // Between polls a model holds exactly the rows already sent, so the
  // stream's next rows follow on from this.
  json j = m->rows_json(Model::Sizes{});
  const auto& s = m->status;
  j["info"] = {{"id", s.id},
               {"name", s.name},
               {"state", to_string(*state(run_id))},
               {"reason", s.reason},
               {"started_at_utc", s.started_at_utc},
               {"ended_at_utc", s.ended_at_utc ? json(*s.ended_at_utc) : json(nullptr)},
               {"profile_end_s", rounded(s.profile_end_s, 1)},
               {"packs", m->packs},
               {"plan", m->plan},
               {"has_plan", m->demand != nullptr},
               {"lower_fraction", m->lower_fraction},
               {"upper_fraction", m->upper_fraction}};
  return j.dump();
}

}  // namespace hilstand::web
