// ResultsReader's reads for following runs while they are written (the live
// view, drivers/web): rows by rowid, each table read by one short statement so
// the writer's checkpoints are not held back.

#include <fmt/format.h>

#include "common/error.h"
#include "store/results_reader.h"
#include "store/row_columns.h"

namespace hilstand::store {
namespace {

using namespace row_columns;

// The columns of a sample after rowid and run_id, and their reading.
std::string sample_columns() {
  std::string c =
      "time_s, set_current_a, cycler_current_a, battery_current_a, string_voltage_v, relay_closed, "
      "parasitic_resistance_ohm";
  for (std::size_t k = 1; k <= kMaxPacksPerString; ++k) c += fmt::format(", pack{}_voltage_v", k);
  return c;
}
SampleRow sample_at(const Statement& s, int first) {
  SampleRow r;
  r.time_s = col(s, first);
  r.set_current_a = col(s, first + 1);
  r.cycler_current_a = col(s, first + 2);
  r.battery_current_a = col(s, first + 3);
  r.string_voltage_v = col(s, first + 4);
  r.relay_closed = s.column_int(first + 5) != 0;
  r.parasitic_resistance_ohm = col(s, first + 6);
  for (std::size_t k = 0; k < kMaxPacksPerString; ++k) r.pack_voltage_v[k] = col(s, first + 7 + static_cast<int>(k));
  return r;
}

constexpr const char* kEstimateColumns = "time_s, pack, soc, soc_std, voltage_est_v, innovation_v, nis";
EstimateRow estimate_at(const Statement& s, int first) {
  EstimateRow r;
  r.time_s = col(s, first);
  r.pack = static_cast<int>(s.column_int(first + 1));
  r.soc = col(s, first + 2);
  r.soc_std = col(s, first + 3);
  r.voltage_est_v = col(s, first + 4);
  r.innovation_v = col(s, first + 5);
  r.nis = col(s, first + 6);
  return r;
}

constexpr const char* kPredictionColumns =
    "time_s, pack, soc_eom_min, soc_eom_median, soc_eom_max, eod_time_min_s, eod_time_median_s, eod_time_max_s, "
    "verdict, probability_complete";
PredictionRow prediction_at(const Statement& s, int first, const std::string& db, std::int64_t rowid) {
  PredictionRow r;
  r.time_s = col(s, first);
  if (!s.is_null(first + 1)) r.pack = static_cast<int>(s.column_int(first + 1));
  r.soc_eom_min = col(s, first + 2);
  r.soc_eom_median = col(s, first + 3);
  r.soc_eom_max = col(s, first + 4);
  r.eod_time_min_s = col(s, first + 5);
  r.eod_time_median_s = col(s, first + 6);
  r.eod_time_max_s = col(s, first + 7);
  r.verdict = parse_column(s, first + 8, &parse_verdict, db, "predictions", "verdict", rowid, kVerdicts);
  r.probability_complete = col(s, first + 9);
  return r;
}

constexpr const char* kParasiticColumns = "time_s, i_p_a, R_p_ohm, R_p_median_ohm, episode";
ParasiticRow parasitic_at(const Statement& s, int first) {
  ParasiticRow r;
  r.time_s = col(s, first);
  r.i_p_a = col(s, first + 1);
  r.R_p_ohm = col(s, first + 2);
  r.R_p_median_ohm = col(s, first + 3);
  r.episode = s.is_null(first + 4) ? 0 : static_cast<int>(s.column_int(first + 4));
  return r;
}

constexpr const char* kEventColumns = "time_s, kind, detail";
EventRow event_at(const Statement& s, int first, const std::string& db, std::int64_t rowid) {
  return {col(s, first), parse_column(s, first + 1, &parse_event_kind, db, "events", "kind", rowid, kEventKinds),
          col_text(s, first + 2)};
}

// Whether a row belongs to a live analysis (or, for events, to no analysis).
constexpr const char* kIsLive = "analysis_id IN (SELECT id FROM analyses WHERE kind = 'live')";

}  // namespace

RowMarks ResultsReader::last_marks() {
  sqlite_only("following runs");  // rowid order: SQLite only (SCHEMA.md, PostgreSQL)
  RowMarks m;
  m.samples = db_->scalar_int("SELECT coalesce(max(rowid), 0) FROM samples", "reading the last sample");
  m.estimates = db_->scalar_int("SELECT coalesce(max(rowid), 0) FROM estimates", "reading the last estimate");
  m.predictions = db_->scalar_int("SELECT coalesce(max(rowid), 0) FROM predictions", "reading the last prediction");
  m.parasitic =
      db_->scalar_int("SELECT coalesce(max(rowid), 0) FROM parasitic_estimates", "reading the last parasitic estimate");
  m.events = db_->scalar_int("SELECT coalesce(max(rowid), 0) FROM events", "reading the last event");
  return m;
}

FollowedRows ResultsReader::rows_after(RowMarks& marks, std::size_t limit) {
  sqlite_only("following runs");  // rowid order: SQLite only (SCHEMA.md, PostgreSQL)
  FollowedRows out;
  const auto n = static_cast<std::int64_t>(limit);
  std::size_t read = 0;
  {
    Statement s(*db_, fmt::format("SELECT rowid, run_id, {} FROM samples WHERE rowid > ? ORDER BY rowid LIMIT ?",
                                  sample_columns()),
                "following the samples");
    s.bind(1, marks.samples).bind(2, n);
    for (read = 0; s.step(); ++read) {
      marks.samples = s.column_int(0);
      out.samples.push_back({s.column_int(1), sample_at(s, 2)});
    }
    out.more |= read == limit;
  }
  {
    Statement s(*db_,
                fmt::format("SELECT rowid, run_id, {} AS live, {} FROM estimates WHERE rowid > ? ORDER BY rowid LIMIT ?",
                            kIsLive, kEstimateColumns),
                "following the estimates");
    s.bind(1, marks.estimates).bind(2, n);
    for (read = 0; s.step(); ++read) {
      marks.estimates = s.column_int(0);
      if (s.column_int(2) != 0) out.estimates.push_back({s.column_int(1), estimate_at(s, 3)});
    }
    out.more |= read == limit;
  }
  {
    Statement s(*db_,
                fmt::format("SELECT rowid, run_id, {} AS live, {} FROM predictions WHERE rowid > ? ORDER BY rowid "
                            "LIMIT ?",
                            kIsLive, kPredictionColumns),
                "following the predictions");
    s.bind(1, marks.predictions).bind(2, n);
    for (read = 0; s.step(); ++read) {
      marks.predictions = s.column_int(0);
      if (s.column_int(2) != 0) out.predictions.push_back({s.column_int(1), prediction_at(s, 3, path(), marks.predictions)});
    }
    out.more |= read == limit;
  }
  {
    Statement s(*db_,
                fmt::format("SELECT rowid, run_id, {} AS live, {} FROM parasitic_estimates WHERE rowid > ? ORDER BY "
                            "rowid LIMIT ?",
                            kIsLive, kParasiticColumns),
                "following the parasitic estimates");
    s.bind(1, marks.parasitic).bind(2, n);
    for (read = 0; s.step(); ++read) {
      marks.parasitic = s.column_int(0);
      if (s.column_int(2) != 0) out.parasitic.push_back({s.column_int(1), parasitic_at(s, 3)});
    }
    out.more |= read == limit;
  }
  {
    Statement s(*db_,
                fmt::format("SELECT rowid, run_id, analysis_id IS NULL OR {} AS live, {} FROM events WHERE rowid > ? "
                            "ORDER BY rowid LIMIT ?",
                            kIsLive, kEventColumns),
                "following the events");
    s.bind(1, marks.events).bind(2, n);
    for (read = 0; s.step(); ++read) {
      marks.events = s.column_int(0);
      if (s.column_int(2) != 0) out.events.push_back({s.column_int(1), event_at(s, 3, path(), marks.events)});
    }
    out.more |= read == limit;
  }
  return out;
}

FollowedRows ResultsReader::run_rows_upto(std::int64_t run_id, const RowMarks& upto) {
  sqlite_only("reading a followed run");  // rowid order: SQLite only (SCHEMA.md, PostgreSQL)
  FollowedRows out;
  const std::int64_t live = db_->scalar_int(
      fmt::format("SELECT coalesce((SELECT id FROM analyses WHERE run_id = {} AND kind = 'live'), 0)", run_id),
      "reading the run's live analysis");
  {
    Statement s(*db_,
                fmt::format("SELECT {} FROM samples WHERE run_id = ? AND rowid <= ? ORDER BY time_s, rowid",
                            sample_columns()),
                "reading the run's samples");
    s.bind(1, run_id).bind(2, upto.samples);
    while (s.step()) out.samples.push_back({run_id, sample_at(s, 0)});
  }
  {
    Statement s(*db_,
                fmt::format("SELECT {} FROM estimates WHERE analysis_id = ? AND rowid <= ? ORDER BY time_s, pack, rowid",
                            kEstimateColumns),
                "reading the run's estimates");
    s.bind(1, live).bind(2, upto.estimates);
    while (s.step()) out.estimates.push_back({run_id, estimate_at(s, 0)});
  }
  {
    Statement s(*db_,
                fmt::format("SELECT rowid, {} FROM predictions WHERE analysis_id = ? AND rowid <= ? "
                            "ORDER BY time_s, pack, rowid",
                            kPredictionColumns),
                "reading the run's predictions");
    s.bind(1, live).bind(2, upto.predictions);
    while (s.step()) out.predictions.push_back({run_id, prediction_at(s, 1, path(), s.column_int(0))});
  }
  {
    Statement s(*db_,
                fmt::format("SELECT {} FROM parasitic_estimates WHERE analysis_id = ? AND rowid <= ? "
                            "ORDER BY time_s, rowid",
                            kParasiticColumns),
                "reading the run's parasitic estimates");
    s.bind(1, live).bind(2, upto.parasitic);
    while (s.step()) out.parasitic.push_back({run_id, parasitic_at(s, 0)});
  }
  {
    Statement s(*db_,
                fmt::format("SELECT rowid, {} FROM events WHERE run_id = ? AND (analysis_id IS NULL OR analysis_id = ?) "
                            "AND rowid <= ? ORDER BY time_s, rowid",
                            kEventColumns),
                "reading the run's events");
    s.bind(1, run_id).bind(2, live).bind(3, upto.events);
    while (s.step()) out.events.push_back({run_id, event_at(s, 1, path(), s.column_int(0))});
  }
  return out;
}

std::vector<RunStatus> ResultsReader::run_statuses() {
  sqlite_only("reading the runs to follow");  // rowid order: SQLite only (SCHEMA.md, PostgreSQL)
  Statement s(*db_,
              "SELECT id, campaign_id, campaign_position, experiment_name, outcome, reason, started_at_utc, "
              "ended_at_utc, profile_end_s FROM runs ORDER BY id",
              "reading the runs");
  std::vector<RunStatus> out;
  while (s.step()) {
    RunStatus r;
    r.id = s.column_int(0);
    r.campaign_id = col_int(s, 1);
    r.campaign_position = col_int(s, 2);
    r.name = col_text(s, 3);
    r.outcome = parse_column(s, 4, &parse_outcome, path(), "runs", "outcome", r.id, kOutcomes);
    r.reason = col_text(s, 5);
    r.started_at_utc = col_text(s, 6);
    if (!s.is_null(7)) r.ended_at_utc = s.column_text(7);
    r.profile_end_s = col(s, 8);
    out.push_back(std::move(r));
  }
  return out;
}

}  // namespace hilstand::store
