#include "store/results_reader.h"

#include <fmt/format.h>

#include <algorithm>
#include <cstring>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <unordered_map>

#include "common/error.h"
#include "store/results_store.h"
#include "store/schema.h"

namespace hilstand::store {
namespace {

// Pragmas that change the connection or the file; refused even though the
// connection is read-only, so `PRAGMA query_only = 0` cannot lift the guard.
constexpr const char* kWritingPragmas[] = {"query_only",   "writable_schema", "journal_mode", "locking_mode",
                                           "user_version", "application_id",  "schema_version"};

int authorize(void*, int action, const char* arg1, const char* arg2, const char*, const char*) {
  if (action == SQLITE_ATTACH || action == SQLITE_DETACH) return SQLITE_DENY;
  if (action == SQLITE_PRAGMA && arg1 && arg2) {
    for (const char* p : kWritingPragmas) {
      if (std::strcmp(arg1, p) == 0) return SQLITE_DENY;
    }
  }
  return SQLITE_OK;
}

std::optional<double> opt_double(const Value& v) {
  if (const auto* d = std::get_if<double>(&v)) return *d;
  if (const auto* i = std::get_if<std::int64_t>(&v)) return static_cast<double>(*i);
  return std::nullopt;
}

std::optional<std::int64_t> opt_int(const Value& v) {
  if (const auto* i = std::get_if<std::int64_t>(&v)) return *i;
  return std::nullopt;
}

std::string text(const Value& v) {
  if (const auto* s = std::get_if<std::string>(&v)) return *s;
  return std::holds_alternative<std::monostate>(v) ? std::string() : format_value(v);
}

QueryResult collect(Statement& s) {
  QueryResult r;
  for (int i = 0; i < s.column_count(); ++i) r.columns.push_back(s.column_name(i));
  while (s.step()) {
    std::vector<Value> row;
    row.reserve(r.columns.size());
    for (int i = 0; i < s.column_count(); ++i) row.push_back(s.column_value(i));
    r.rows.push_back(std::move(row));
  }
  s.reset();
  return r;
}

constexpr const char* kSummaryColumns =
    "id, campaign_id, campaign_position, name, outcome, reason, started_at_utc, ended_at_utc, seed, duration_s, "
    "sample_count, final_soc, first_unsafe_time_s, first_detection_time_s, cutoff_time_s, rp_estimate_ohm";

RunSummary summary_from(const std::vector<Value>& row, bool writer_alive) {
  RunSummary s;
  s.id = opt_int(row[0]).value_or(0);
  s.campaign_id = opt_int(row[1]);
  s.campaign_position = opt_int(row[2]);
  s.name = text(row[3]);
  s.outcome = text(row[4]);
  s.reason = text(row[5]);
  s.started_at_utc = text(row[6]);
  s.ended_at_utc = text(row[7]);
  s.seed = opt_int(row[8]);
  s.duration_s = opt_double(row[9]);
  s.sample_count = opt_int(row[10]).value_or(0);
  s.final_soc = opt_double(row[11]);
  s.first_unsafe_time_s = opt_double(row[12]);
  s.first_detection_time_s = opt_double(row[13]);
  s.cutoff_time_s = opt_double(row[14]);
  s.rp_estimate_ohm = opt_double(row[15]);
  if (s.outcome == "running" && !writer_alive) {
    // The file still says running, but nobody is writing: tell the truth now;
    // the next writer to open the file records it.
    s.outcome = "interrupted";
    s.reason = "the writing process is gone (crash, kill or power loss); not yet marked in the file";
  }
  return s;
}

// The live analysis's parasitic episodes of one run (or of every run), by run.
void fill_episodes(Database& db, const std::vector<RunSummary*>& runs, std::optional<std::int64_t> only_run) {
  std::unordered_map<std::int64_t, RunSummary*> by_id;
  for (RunSummary* r : runs) by_id.emplace(r->id, r);
  Statement s(db,
              std::string("SELECT a.run_id, pe.episode, pe.first_time_s, pe.last_time_s, pe.R_p_ohm "
                          "FROM parasitic_episodes pe JOIN analyses a ON a.id = pe.analysis_id AND a.kind = 'live' ") +
                  (only_run ? "WHERE a.run_id = ? " : "") + "ORDER BY a.run_id, pe.episode",
              "reading parasitic episodes");
  if (only_run) s.bind(1, *only_run);
  while (s.step()) {
    if (auto it = by_id.find(s.column_int(0)); it != by_id.end()) {
      it->second->rp_episodes.push_back(
          {static_cast<int>(s.column_int(1)), s.column_double(2), s.column_double(3), s.column_optional_double(4)});
    }
  }
}

}  // namespace

std::optional<ExportTable> parse_export_table(std::string_view name) {
  if (name == "samples") return ExportTable::kSamples;
  if (name == "events") return ExportTable::kEvents;
  if (name == "estimates") return ExportTable::kEstimates;
  if (name == "predictions") return ExportTable::kPredictions;
  if (name == "parasitic") return ExportTable::kParasitic;
  return std::nullopt;
}

std::unique_ptr<Database> open_for_reading(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    throw StoreError(path, "opening", 0,
                     "no results database here (run an experiment with `hilstand run` first, or give --db FILE)");
  }
  auto db = std::make_unique<Database>(path, OpenMode::kReadOnly);
  const std::int64_t app = db->scalar_int("PRAGMA application_id", "reading the application id");
  const std::int64_t version = db->scalar_int("PRAGMA user_version", "reading the schema version");
  const std::int64_t objects = db->scalar_int("SELECT COUNT(*) FROM sqlite_schema", "reading the schema");
  if (app == 0 && version == 0 && objects == 0) {
    throw StoreError(path, "opening", 0, "the file is empty: no run has been recorded in it yet");
  }
  if (app == kApplicationId && version < kSchemaVersion) {
    db.reset();
    {
      Database writer(path, OpenMode::kReadWrite);
      check_and_migrate(writer, true);
    }
    db = std::make_unique<Database>(path, OpenMode::kReadOnly);
  }
  check_and_migrate(*db, false);  // refuses another program's file or a newer schema
  db->exec("PRAGMA query_only = ON", "making the connection query-only");
  return db;
}

namespace {

constexpr const char* kAnalysisColumns =
    "id, run_id, name, kind, created_at_utc, hilstand_version, settings_json, estimate_count, prediction_count, "
    "parasitic_count, final_soc, first_unsafe_time_s, first_detection_time_s, rp_estimate_ohm";

AnalysisSummary analysis_from(const std::vector<Value>& row) {
  AnalysisSummary a;
  a.id = opt_int(row[0]).value_or(0);
  a.run_id = opt_int(row[1]).value_or(0);
  a.name = text(row[2]);
  a.kind = text(row[3]);
  a.created_at_utc = text(row[4]);
  a.hilstand_version = text(row[5]);
  a.settings_json = text(row[6]);
  a.estimate_count = opt_int(row[7]).value_or(0);
  a.prediction_count = opt_int(row[8]).value_or(0);
  a.parasitic_count = opt_int(row[9]).value_or(0);
  a.final_soc = opt_double(row[10]);
  a.first_unsafe_time_s = opt_double(row[11]);
  a.first_detection_time_s = opt_double(row[12]);
  a.rp_estimate_ohm = opt_double(row[13]);
  return a;
}

}  // namespace

std::vector<AnalysisSummary> list_analyses(Database& db, std::int64_t run_id) {
  Statement s(db,
              fmt::format("SELECT {} FROM analysis_summary WHERE run_id = ? ORDER BY kind = 'live' DESC, id",
                          kAnalysisColumns),
              "listing a run's analyses");
  s.bind(1, run_id);
  std::vector<AnalysisSummary> out;
  for (const auto& row : collect(s).rows) out.push_back(analysis_from(row));
  return out;
}

AnalysisSummary find_analysis(Database& db, std::int64_t run_id, std::string_view id_or_name) {
  const std::vector<AnalysisSummary> all = list_analyses(db, run_id);
  auto names = [&] {
    std::string list;
    for (const auto& a : all) list += fmt::format("{}{} ({})", list.empty() ? "" : ", ", a.id, a.name);
    return list.empty() ? std::string("none") : list;
  };
  if (id_or_name.empty()) {
    for (const auto& a : all) {
      if (a.kind == "live") return a;
    }
    throw InputError(db.path(), 0, fmt::format("run {} has no live analysis (is there such a run?)", run_id));
  }
  const bool numeric = std::all_of(id_or_name.begin(), id_or_name.end(), [](char c) { return c >= '0' && c <= '9'; });
  for (const auto& a : all) {
    if (a.name == id_or_name || (numeric && std::to_string(a.id) == id_or_name)) return a;
  }
  std::string where;
  if (numeric) {
    Statement s(db, "SELECT run_id, name FROM analyses WHERE id = ?", "finding an analysis");
    s.bind(1, static_cast<std::int64_t>(std::stoll(std::string(id_or_name))));
    if (s.step()) {
      where = fmt::format(": analysis {} ('{}') is run {}'s; for several runs name the analysis instead",
                          id_or_name, s.column_text(1), s.column_int(0));
    }
  }
  throw InputError(db.path(), 0,
                   fmt::format("run {} has no analysis '{}'{} (its analyses: {}; `hilstand show {}` lists them)",
                               run_id, id_or_name, where, names(), run_id));
}

ResultsReader::ResultsReader(std::string path) {
  db_ = open_for_reading(path);
  sqlite3_set_authorizer(db_->handle(), authorize, nullptr);
}

std::vector<AnalysisSummary> ResultsReader::list_analyses(std::int64_t run_id) {
  return store::list_analyses(*db_, run_id);
}

AnalysisSummary ResultsReader::find_analysis(std::int64_t run_id, std::string_view id_or_name) {
  return store::find_analysis(*db_, run_id, id_or_name);
}

ResultsReader::~ResultsReader() = default;

bool ResultsReader::writer_active() const { return store::writer_active(db_->path()); }

std::vector<RunSummary> ResultsReader::list_runs() {
  const bool alive = writer_active();
  Statement s(*db_, fmt::format("SELECT {} FROM run_summary ORDER BY id", kSummaryColumns), "listing runs");
  const QueryResult r = collect(s);
  std::vector<RunSummary> runs;
  for (const auto& row : r.rows) runs.push_back(summary_from(row, alive));
  std::vector<RunSummary*> targets;
  for (auto& run : runs) targets.push_back(&run);
  fill_episodes(*db_, targets, std::nullopt);
  return runs;
}

std::optional<RunDetails> ResultsReader::show_run(std::int64_t run_id) {
  const bool alive = writer_active();
  RunDetails d;
  {
    Statement s(*db_, fmt::format("SELECT {} FROM run_summary WHERE id = ?", kSummaryColumns), "reading a run");
    s.bind(1, run_id);
    const QueryResult r = collect(s);
    if (r.rows.empty()) return std::nullopt;
    d.summary = summary_from(r.rows[0], alive);
    fill_episodes(*db_, {&d.summary}, run_id);
  }
  {
    Statement s(*db_,
                "SELECT runs.experiment_path, runs.experiment_sha256, runs.hilstand_version, runs.stand_identity, "
                "runs.settings_json, a.estimate_count, a.prediction_count, a.parasitic_count, "
                "(SELECT COUNT(*) FROM events v WHERE v.run_id = runs.id "
                "   AND (v.analysis_id IS NULL OR v.analysis_id = a.id)) "
                "FROM runs LEFT JOIN analysis_summary a ON a.run_id = runs.id AND a.kind = 'live' "
                "WHERE runs.id = ?",
                "reading a run");
    s.bind(1, run_id);
    if (!s.step()) return std::nullopt;
    d.experiment_path = s.column_text(0);
    d.experiment_sha256 = s.column_text(1);
    d.hilstand_version = s.column_text(2);
    d.stand_identity = s.column_text(3);
    d.settings_json = s.column_text(4);
    d.estimate_count = s.column_int(5);
    d.prediction_count = s.column_int(6);
    d.parasitic_count = s.column_int(7);
    d.event_count = s.column_int(8);
  }
  Statement e(*db_,
              "SELECT time_s, kind, detail FROM events v WHERE run_id = ?1 AND (analysis_id IS NULL OR analysis_id = "
              "(SELECT id FROM analyses WHERE run_id = ?1 AND kind = 'live')) ORDER BY time_s, rowid",
              "reading a run's events");
  e.bind(1, run_id);
  d.events = collect(e);
  d.analyses = list_analyses(run_id);
  return d;
}

QueryResult ResultsReader::export_table(std::int64_t run_id, ExportTable table,
                                        std::optional<std::int64_t> analysis_id) {
  std::int64_t analysis = -1;  // no rows for a run with no live analysis (no such run)
  if (analysis_id) {
    analysis = *analysis_id;
  } else {
    for (const auto& a : list_analyses(run_id)) {
      if (a.kind == "live") analysis = a.id;
    }
  }
  const char* sql = nullptr;
  switch (table) {
    case ExportTable::kSamples:
      sql = "SELECT time_s, set_current_a, cycler_current_a, battery_current_a, string_voltage_v, pack1_voltage_v, "
            "pack2_voltage_v, relay_closed, parasitic_resistance_ohm FROM samples WHERE run_id = ? "
            "ORDER BY time_s, rowid";
      break;
    case ExportTable::kEvents:
      sql = "SELECT time_s, kind, detail FROM events WHERE run_id = ?1 AND (analysis_id IS NULL OR analysis_id = ?2) "
            "ORDER BY time_s, rowid";
      break;
    case ExportTable::kEstimates:
      sql = "SELECT time_s, pack, soc, soc_std, voltage_est_v, innovation_v, nis FROM estimates "
            "WHERE run_id = ?1 AND analysis_id = ?2 ORDER BY time_s, pack, rowid";
      break;
    case ExportTable::kPredictions:
      sql = "SELECT time_s, pack, soc_eom_min, soc_eom_median, soc_eom_max, eod_time_min_s, eod_time_median_s, "
            "eod_time_max_s, verdict, probability_complete FROM predictions WHERE run_id = ?1 AND analysis_id = ?2 "
            "ORDER BY time_s, pack, rowid";
      break;
    case ExportTable::kParasitic:
      sql = "SELECT time_s, i_p_a, R_p_ohm, R_p_median_ohm FROM parasitic_estimates "
            "WHERE run_id = ?1 AND analysis_id = ?2 ORDER BY time_s, rowid";
      break;
  }
  Statement s(*db_, sql, "exporting a table");
  s.bind(1, run_id);
  if (table != ExportTable::kSamples) s.bind(2, analysis);
  return collect(s);
}

QueryResult ResultsReader::query(std::string_view sql) {
  Statement s(*db_, sql, "running the query");
  if (!s.read_only()) {
    throw StoreError(db_->path(), "running the query", SQLITE_READONLY,
                     "the statement would change the database; `hilstand query` only reads (nothing was changed)");
  }
  return collect(s);
}

std::string format_value(const Value& v) {
  if (std::holds_alternative<std::monostate>(v)) return "";
  if (const auto* i = std::get_if<std::int64_t>(&v)) return fmt::format("{}", *i);
  if (const auto* d = std::get_if<double>(&v)) return fmt::format("{}", *d);
  return std::get<std::string>(v);
}

void write_csv(const QueryResult& r, std::ostream& out) {
  auto field = [](const std::string& s) {
    if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
    std::string q = "\"";
    for (char c : s) {
      if (c == '"') q += '"';
      q += c;
    }
    return q + "\"";
  };
  for (std::size_t i = 0; i < r.columns.size(); ++i) out << (i ? "," : "") << field(r.columns[i]);
  out << '\n';
  for (const auto& row : r.rows) {
    for (std::size_t i = 0; i < row.size(); ++i) out << (i ? "," : "") << field(format_value(row[i]));
    out << '\n';
  }
}

void write_json(const QueryResult& r, std::ostream& out) {
  nlohmann::ordered_json rows = nlohmann::ordered_json::array();
  for (const auto& row : r.rows) {
    nlohmann::ordered_json obj = nlohmann::ordered_json::object();
    for (std::size_t i = 0; i < row.size(); ++i) {
      const Value& v = row[i];
      if (const auto* n = std::get_if<std::int64_t>(&v)) {
        obj[r.columns[i]] = *n;
      } else if (const auto* d = std::get_if<double>(&v)) {
        obj[r.columns[i]] = *d;
      } else if (const auto* s = std::get_if<std::string>(&v)) {
        obj[r.columns[i]] = *s;
      } else {
        obj[r.columns[i]] = nullptr;
      }
    }
    rows.push_back(std::move(obj));
  }
  out << rows.dump(2) << '\n';
}

void write_table(const QueryResult& r, std::ostream& out) {
  constexpr std::size_t kMaxWidth = 60;  // long text (experiment files) would swamp a terminal
  auto cell = [&](const Value& v) {
    // Ten significant digits: 2.9 s, not 2.9000000000000004 (csv and json keep every digit).
    std::string s = std::holds_alternative<double>(v) ? fmt::format("{:.10g}", std::get<double>(v)) : format_value(v);
    std::replace(s.begin(), s.end(), '\n', ' ');
    if (s.size() > kMaxWidth) s = s.substr(0, kMaxWidth - 3) + "...";
    return s;
  };
  std::vector<std::size_t> width(r.columns.size());
  for (std::size_t i = 0; i < r.columns.size(); ++i) width[i] = r.columns[i].size();
  std::vector<std::vector<std::string>> cells;
  for (const auto& row : r.rows) {
    std::vector<std::string> line;
    for (std::size_t i = 0; i < row.size(); ++i) {
      line.push_back(cell(row[i]));
      width[i] = std::max(width[i], line.back().size());
    }
    cells.push_back(std::move(line));
  }
  auto print_line = [&](const std::vector<std::string>& line, const std::vector<Value>* values) {
    for (std::size_t i = 0; i < line.size(); ++i) {
      const bool numeric = values && !std::holds_alternative<std::string>((*values)[i]);
      const std::string pad(width[i] - line[i].size(), ' ');
      out << (i ? "  " : "") << (numeric ? pad + line[i] : line[i] + (i + 1 < line.size() ? pad : ""));
    }
    out << '\n';
  };
  print_line(r.columns, nullptr);
  for (std::size_t k = 0; k < cells.size(); ++k) print_line(cells[k], &r.rows[k]);
}

}  // namespace hilstand::store
