#include "store/results_reader.h"
#include "store/row_columns.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cstring>
#include <filesystem>
#include <regex>
#include <unordered_map>

#include <sys/stat.h>
#include <unistd.h>

#include "common/error.h"
#include "store/results_store.h"
#include "store/schema.h"
#include "store/sqlite_connection.h"

namespace hilstand::store {
namespace {

// The only pragmas a reader's statements may use, as table-valued functions
// (`SELECT * FROM pragma_table_info('runs')`): they describe the schema and
// change nothing. Every other pragma, in any case and in any form, is denied,
// so `PRAGMA query_only = 0` or `pragma_journal_mode` cannot lift a guard.
constexpr const char* kSchemaPragmas[] = {"table_info",  "table_xinfo", "index_list",
                                          "index_info",  "index_xinfo", "foreign_key_list"};

int authorize(void*, int action, const char* arg1, const char*, const char*, const char*) {
  if (action == SQLITE_ATTACH || action == SQLITE_DETACH) return SQLITE_DENY;
  if (action == SQLITE_PRAGMA) {
    for (const char* p : kSchemaPragmas) {
      if (arg1 && sqlite3_stricmp(arg1, p) == 0) return SQLITE_OK;
    }
    return SQLITE_DENY;
  }
  return SQLITE_OK;
}

// The first keyword of `sql`, upper-cased, after whitespace and comments.
std::string first_keyword(std::string_view sql) {
  std::size_t i = 0;
  while (i < sql.size()) {
    if (std::isspace(static_cast<unsigned char>(sql[i]))) {
      ++i;
    } else if (sql.compare(i, 2, "--") == 0) {
      const std::size_t end = sql.find('\n', i);
      i = end == std::string_view::npos ? sql.size() : end + 1;
    } else if (sql.compare(i, 2, "/*") == 0) {
      const std::size_t end = sql.find("*/", i + 2);
      i = end == std::string_view::npos ? sql.size() : end + 2;
    } else {
      break;
    }
  }
  std::string word;
  while (i < sql.size() && (std::isalnum(static_cast<unsigned char>(sql[i])) || sql[i] == '_')) {
    word += static_cast<char>(std::toupper(static_cast<unsigned char>(sql[i++])));
  }
  return word;
}

// Collects the rows a sink is given (for the callers that want them all).
class CollectingSink : public RowSink {
 public:
  explicit CollectingSink(QueryResult& r) : r_(r) {}
  void columns(const std::vector<std::string>& names) override { r_.columns = names; }
  void row(const std::vector<Value>& values) override { r_.rows.push_back(values); }

 private:
  QueryResult& r_;
};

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

QueryResult collect(SqlQuery& s) {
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
    "id, campaign_id, campaign_position, experiment_name, outcome, reason, started_at_utc, ended_at_utc, seed, duration_s, "
    "sample_count, final_soc, first_unsafe_time_s, first_detection_time_s, cutoff_time_s, rp_estimate_ohm, uuid, "
    "stand_host, stand_identity, cycler_serial, channel";

RunSummary summary_from(const std::vector<Value>& row, bool writer_alive, const std::string& db_path) {
  RunSummary s;
  s.id = opt_int(row[0]).value_or(0);
  s.campaign_id = opt_int(row[1]);
  s.campaign_position = opt_int(row[2]);
  s.name = text(row[3]);
  if (const std::optional<RunOutcome> o = parse_outcome(text(row[4]))) {
    s.outcome = *o;
  } else {
    throw StoreError(db_path, "reading runs", 0,
                     fmt::format("runs.outcome of run {} is '{}', which this hilstand does not know (it knows {}); "
                                 "the file may have been written by a newer hilstand",
                                 s.id, text(row[4]), row_columns::kOutcomes));
  }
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
  s.uuid = text(row[16]);
  s.stand_host = text(row[17]);
  s.stand_identity = text(row[18]);
  s.cycler_serial = text(row[19]);
  s.channel = opt_int(row[20]);
  if (s.outcome == RunOutcome::kRunning && !writer_alive) {
    // The file still says running, but nobody is writing: tell the truth now;
    // the next writer to open the file records it.
    s.outcome = RunOutcome::kInterrupted;
    s.reason = "the writing process is gone (crash, kill or power loss); not yet marked in the file";
  }
  return s;
}

// The live analysis's parasitic episodes of one run (or of every run), by run.
void fill_episodes(SqlConnection& db, const std::vector<RunSummary*>& runs, std::optional<std::int64_t> only_run) {
  std::unordered_map<std::int64_t, RunSummary*> by_id;
  for (RunSummary* r : runs) by_id.emplace(r->id, r);
  auto s = db.prepare(std::string("SELECT a.run_id, pe.episode, pe.first_time_s, pe.last_time_s, pe.R_p_ohm "
                          "FROM parasitic_episodes pe JOIN analyses a ON a.id = pe.analysis_id AND a.kind = 'live' ") +
                  (only_run ? "WHERE a.run_id = ? " : "") + "ORDER BY a.run_id, pe.episode",
              "reading parasitic episodes");
  if (only_run) s->bind(1, *only_run);
  while (s->step()) {
    if (auto it = by_id.find(s->column_int(0)); it != by_id.end()) {
      it->second->rp_episodes.push_back(
          {static_cast<int>(s->column_int(1)), s->column_double(2), s->column_double(3), s->column_optional_double(4)});
    }
  }
}

}  // namespace

namespace {

// A procedure run's steps, in the order played.
constexpr const char* kStepsSql =
    "SELECT step_index AS step, name, kind, started_s, ended_s, end_reason, charge_c / 3600.0 AS charge_ah FROM steps "
    "WHERE run_id = ?1 ORDER BY step_index";

}  // namespace

std::optional<ExportTable> parse_export_table(std::string_view name) {
  if (name == "samples") return ExportTable::kSamples;
  if (name == "events") return ExportTable::kEvents;
  if (name == "estimates") return ExportTable::kEstimates;
  if (name == "predictions") return ExportTable::kPredictions;
  if (name == "parasitic") return ExportTable::kParasitic;
  if (name == "steps") return ExportTable::kSteps;
  return std::nullopt;
}

std::unique_ptr<Database> open_for_reading(const std::string& path) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) {
    throw StoreError(path, "opening", 0,
                     "no results database here (run an experiment with `hilstand run` first, or give --db FILE)");
  }
  // Read-write but query-only (PRAGMA query_only and the statement checks
  // below), so that when it is the last connection its close removes the
  // -wal and -shm files it needed, as the writer's does: a read leaves the
  // directory as it found it. A read-only connection cannot remove them. A
  // file we may not write is opened read-only, as before.
  const OpenMode mode = ::access(path.c_str(), W_OK) == 0 ? OpenMode::kReadWrite : OpenMode::kReadOnly;
  // SQLite finds the WAL by the path (`<path>-wal`), so a file with several
  // names (hard links) read by another name than its live writer's would not
  // see the writer's rows, and could recover a WAL of its own over them.
  struct stat st {};
  if (::stat(path.c_str(), &st) == 0 && st.st_nlink > 1 && writer_active(path) &&
      !std::filesystem::exists(path + "-wal", ec)) {
    throw StoreError(path, "opening", 0,
                     fmt::format("a writer is active through another of its {} names (hard links); SQLite keeps the "
                                 "live rows beside the name the writer opened: read it by that name, or after the run",
                                 st.st_nlink));
  }
  auto db = std::make_unique<Database>(path, mode);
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
    db = std::make_unique<Database>(path, mode);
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
  // The schema's CHECK clause admits only the kinds there are.
  a.kind = parse_analysis_kind(text(row[3])).value_or(AnalysisKind::kReprocess);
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

std::vector<AnalysisSummary> list_analyses(SqlConnection& db, std::int64_t run_id) {
  auto s = db.prepare(fmt::format("SELECT {} FROM analysis_summary WHERE run_id = ? ORDER BY kind = 'live' DESC, id",
                          kAnalysisColumns),
              "listing a run's analyses");
  s->bind(1, run_id);
  std::vector<AnalysisSummary> out;
  for (const auto& row : collect(*s).rows) out.push_back(analysis_from(row));
  return out;
}

AnalysisSummary find_analysis(SqlConnection& db, std::int64_t run_id, std::string_view id_or_name) {
  const std::vector<AnalysisSummary> all = list_analyses(db, run_id);
  auto names = [&] {
    std::string list;
    for (const auto& a : all) list += fmt::format("{}{} ({})", list.empty() ? "" : ", ", a.id, a.name);
    return list.empty() ? std::string("none") : list;
  };
  if (id_or_name.empty()) {
    for (const auto& a : all) {
      if (a.kind == AnalysisKind::kLive) return a;
    }
    throw InputError(db.name(), 0, fmt::format("run {} has no live analysis (is there such a run?)", run_id));
  }
  const bool numeric = std::all_of(id_or_name.begin(), id_or_name.end(), [](char c) { return c >= '0' && c <= '9'; });
  for (const auto& a : all) {
    if (a.name == id_or_name || (numeric && std::to_string(a.id) == id_or_name)) return a;
  }
  std::string where;
  if (numeric) {
    auto s = db.prepare("SELECT run_id, name FROM analyses WHERE id = ?", "finding an analysis");
    s->bind(1, static_cast<std::int64_t>(std::stoll(std::string(id_or_name))));
    if (s->step()) {
      where = fmt::format(": analysis {} ('{}') is run {}'s; for several runs name the analysis instead",
                          id_or_name, s->column_text(1), s->column_int(0));
    }
  }
  throw InputError(db.name(), 0,
                   fmt::format("run {} has no analysis '{}'{} (its analyses: {}; `hilstand show {}` lists them)",
                               run_id, id_or_name, where, names(), run_id));
}

ResultsReader::ResultsReader(std::string path)
    : ResultsReader(std::make_unique<SqliteConnection>(open_for_reading(path))) {}

ResultsReader::ResultsReader(std::unique_ptr<SqlConnection> connection)
    : conn_(std::move(connection)), db_(conn_->sqlite()) {
  if (db_) sqlite3_set_authorizer(db_->handle(), authorize, nullptr);
}

std::vector<AnalysisSummary> ResultsReader::list_analyses(std::int64_t run_id) {
  return store::list_analyses(*conn_, run_id);
}

AnalysisSummary ResultsReader::find_analysis(std::int64_t run_id, std::string_view id_or_name) {
  return store::find_analysis(*conn_, run_id, id_or_name);
}

ResultsReader::~ResultsReader() = default;

bool ResultsReader::writer_active() const { return db_ && store::writer_active(db_->path()); }

Database& ResultsReader::sqlite_only(std::string_view what) {
  if (!db_) {
    throw StoreError(path(), std::string(what), 0,
                     "only an SQLite results database can be followed live (hilstand serve, run --serve); on "
                     "PostgreSQL use runs, show, export, query, report and metrics");
  }
  return *db_;
}

void check_since(const std::string& since) {
  static const std::regex kForm(R"(\d{4}-\d{2}-\d{2}(T\d{2}:\d{2}(:\d{2}(\.\d+)?)?Z?)?)");
  if (!since.empty() && !std::regex_match(since, kForm)) {
    throw InputError(fmt::format("--since '{}': give a date (2026-12-01) or a UTC time (2026-12-01T08:00:00Z)", since));
  }
}

namespace {

bool wanted(const RunSummary& s, const RunFilter& f) {
  if (!f.host.empty() && s.stand_host != f.host) return false;
  if (!f.stand.empty() && s.cycler_serial != f.stand && s.stand_identity.find(f.stand) == std::string::npos) {
    return false;
  }
  // ISO 8601 UTC text orders as the times do; a date alone is the start of that day.
  return f.since.empty() || s.started_at_utc >= f.since;
}

}  // namespace

std::vector<RunSummary> ResultsReader::list_runs(const RunFilter& filter) {
  check_since(filter.since);
  // On PostgreSQL no lock tells a live writer from a dead one: a run is shown as stored.
  const bool alive = db_ ? writer_active() : true;
  auto s = conn_->prepare(fmt::format("SELECT {} FROM run_summary ORDER BY id", kSummaryColumns), "listing runs");
  const QueryResult r = collect(*s);
  std::vector<RunSummary> runs;
  for (const auto& row : r.rows) {
    RunSummary run = summary_from(row, alive, path());
    if (wanted(run, filter)) runs.push_back(std::move(run));
  }
  std::vector<RunSummary*> targets;
  for (auto& run : runs) targets.push_back(&run);
  fill_episodes(*conn_, targets, std::nullopt);
  return runs;
}

std::optional<RunDetails> ResultsReader::show_run(std::int64_t run_id) {
  const bool alive = db_ ? writer_active() : true;
  RunDetails d;
  {
    auto s = conn_->prepare(fmt::format("SELECT {} FROM run_summary WHERE id = ?", kSummaryColumns), "reading a run");
    s->bind(1, run_id);
    const QueryResult r = collect(*s);
    if (r.rows.empty()) return std::nullopt;
    d.summary = summary_from(r.rows[0], alive, path());
    fill_episodes(*conn_, {&d.summary}, run_id);
  }
  {
    auto s = conn_->prepare("SELECT runs.experiment_path, runs.experiment_sha256, runs.hilstand_version, runs.stand_identity, "
                "runs.settings_json, a.estimate_count, a.prediction_count, a.parasitic_count, "
                "(SELECT COUNT(*) FROM events v WHERE v.run_id = runs.id "
                "   AND (v.analysis_id IS NULL OR v.analysis_id = a.id)), runs.end_kind "
                "FROM runs LEFT JOIN analysis_summary a ON a.run_id = runs.id AND a.kind = 'live' "
                "WHERE runs.id = ?",
                "reading a run");
    s->bind(1, run_id);
    if (!s->step()) return std::nullopt;
    d.experiment_path = s->column_text(0);
    d.experiment_sha256 = s->column_text(1);
    d.hilstand_version = s->column_text(2);
    d.stand_identity = s->column_text(3);
    d.settings_json = s->column_text(4);
    d.estimate_count = s->column_int(5);
    d.prediction_count = s->column_int(6);
    d.parasitic_count = s->column_int(7);
    d.event_count = s->column_int(8);
    d.end_kind = row_columns::parse_column(*s, 9, &parse_end_kind, path(), "runs", "end_kind", run_id, row_columns::kEndKinds);
    if (d.summary.outcome == RunOutcome::kInterrupted) d.end_kind = EndKind::kInterrupted;  // marked or not yet
  }
  auto e = conn_->prepare("SELECT time_s, kind, detail FROM events v WHERE run_id = ?1 AND (analysis_id IS NULL OR analysis_id = "
              "(SELECT id FROM analyses WHERE run_id = ?1 AND kind = 'live')) ORDER BY time_s, rowid",
              "reading a run's events");
  e->bind(1, run_id);
  d.events = collect(*e);
  auto st = conn_->prepare(kStepsSql, "reading a run's procedure steps");
  st->bind(1, run_id);
  d.steps = collect(*st);
  d.analyses = list_analyses(run_id);
  return d;
}

std::map<std::int64_t, ResultsReader::Forwarded> ResultsReader::forwarding() {
  std::map<std::int64_t, Forwarded> out;
  if (engine() != SqlEngine::kSqlite) return out;
  auto exists = conn_->prepare("SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'forwarding'",
                               "looking for the forwarding table");
  if (!exists->step()) return out;
  auto s = conn_->prepare("SELECT run_id, target, end_forwarded FROM forwarding", "reading what was forwarded");
  while (s->step()) out[s->column_int(0)] = {s->column_text(1), s->column_int(2) != 0};
  return out;
}

QueryResult ResultsReader::active_runs() {
  auto s = conn_->prepare(R"(
      SELECT r.id AS run, r.channel AS channel, r.experiment_name AS name,
             s.time_s AS run_time_s, s.pack1_voltage_v AS pack1_v, s.pack2_voltage_v AS pack2_v,
             CASE WHEN s.relay_closed <> 0 THEN s.parasitic_resistance_ohm END AS relay_ohm,
             p.verdict, p.probability_complete
      FROM runs r
      LEFT JOIN samples s ON s.run_id = r.id
           AND s.time_s = (SELECT max(time_s) FROM samples WHERE run_id = r.id)
      LEFT JOIN predictions p ON p.run_id = r.id
           AND p.rowid = (SELECT rowid FROM predictions WHERE run_id = r.id ORDER BY time_s DESC, pack LIMIT 1)
      WHERE r.outcome = 'running'
      ORDER BY channel, r.id)",
                          "reading the runs being written");
  return collect(*s);
}

QueryResult ResultsReader::export_table(std::int64_t run_id, ExportTable table,
                                        std::optional<std::int64_t> analysis_id) {
  std::int64_t analysis = -1;  // no rows for a run with no live analysis (no such run)
  if (analysis_id) {
    analysis = *analysis_id;
  } else {
    for (const auto& a : list_analyses(run_id)) {
      if (a.kind == AnalysisKind::kLive) analysis = a.id;
    }
  }
  std::string samples_sql;
  const char* sql = nullptr;
  switch (table) {
    case ExportTable::kSamples: {
      // pack1..packN, N the run's pack count (at least 2, the columns every
      // version has had), so a 2-pack run exports as it always did.
      auto count = conn_->prepare("SELECT MAX(" + highest_pack_sql() + ") FROM samples WHERE run_id = ?",
                      "counting a run's packs");
      count->bind(1, run_id);
      const std::int64_t packs = count->step() && !count->is_null(0) ? count->column_int(0) : 2;
      samples_sql = "SELECT time_s, set_current_a, cycler_current_a, battery_current_a, string_voltage_v";
      for (std::int64_t k = 1; k <= packs; ++k) samples_sql += fmt::format(", pack{}_voltage_v", k);
      samples_sql += ", relay_closed, parasitic_resistance_ohm FROM samples WHERE run_id = ? ORDER BY time_s, rowid";
      sql = samples_sql.c_str();
      break;
    }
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
      // Quoted aliases: PostgreSQL folds an unquoted name to lower case.
      sql = "SELECT time_s, i_p_a, R_p_ohm AS \"R_p_ohm\", R_p_median_ohm AS \"R_p_median_ohm\", episode "
            "FROM parasitic_estimates "
            "WHERE run_id = ?1 AND analysis_id = ?2 ORDER BY time_s, rowid";
      break;
    case ExportTable::kSteps: sql = kStepsSql; break;  // the run's own, as the samples
  }
  auto s = conn_->prepare(sql, "exporting a table");
  s->bind(1, run_id);
  if (table != ExportTable::kSamples && table != ExportTable::kSteps) s->bind(2, analysis);
  return collect(*s);
}

QueryResult ResultsReader::query(std::string_view sql) {
  QueryResult r;
  CollectingSink sink(r);
  query(sql, sink);
  return r;
}

namespace {

// Hands every row of `s` (an SqlQuery, or SQLite's own Statement) to `sink`, as they are stepped.
template <typename Query>
void stream(Query& s, RowSink& sink) {
  std::vector<std::string> names;
  for (int i = 0; i < s.column_count(); ++i) names.push_back(s.column_name(i));
  sink.columns(names);
  std::vector<Value> row(names.size());
  while (s.step()) {
    for (int i = 0; i < s.column_count(); ++i) row[i] = s.column_value(i);
    sink.row(row);
  }
  s.reset();
  sink.end();
}

// The statements `hilstand query` passes to PostgreSQL: those that read. The
// read-only transaction refuses a write whatever the first word; this refuses
// before the server is asked, and keeps a user's COMMIT or SET from ending
// or loosening the transaction the query runs in.
constexpr const char* kPostgresReadKeywords[] = {"SELECT", "WITH", "VALUES", "TABLE", "EXPLAIN", "SHOW"};

}  // namespace

void ResultsReader::query(std::string_view sql, RowSink& sink, const std::function<bool()>& stop,
                          std::chrono::milliseconds timeout) {
  if (!db_) {
    query_postgres(sql, sink, timeout);
    return;
  }
  if (first_keyword(sql) == "PRAGMA") {
    throw StoreError(db_->path(), "running the query", SQLITE_AUTH,
                     "pragmas are refused: `hilstand query` runs queries (for the schema, SELECT from sqlite_schema "
                     "or pragma_table_info('TABLE'))");
  }
  Statement s(*db_, sql, "running the query");
  if (!s.read_only()) {
    throw StoreError(db_->path(), "running the query", SQLITE_READONLY,
                     "the statement would change the database; `hilstand query` only reads (nothing was changed)");
  }
  // Asked every few thousand virtual-machine steps; a true answer interrupts the statement.
  struct Progress {
    static int check(void* stop) { return (*static_cast<const std::function<bool()>*>(stop))() ? 1 : 0; }
  };
  if (stop) sqlite3_progress_handler(db_->handle(), 10000, &Progress::check, const_cast<std::function<bool()>*>(&stop));
  struct ClearProgress {
    sqlite3* db;
    ~ClearProgress() { sqlite3_progress_handler(db, 0, nullptr, nullptr); }
  } clear{db_->handle()};
  stream(s, sink);
}

void ResultsReader::query_postgres(std::string_view sql, RowSink& sink, std::chrono::milliseconds timeout) {
  const std::string keyword = first_keyword(sql);
  if (std::none_of(std::begin(kPostgresReadKeywords), std::end(kPostgresReadKeywords),
                   [&](const char* k) { return keyword == k; })) {
    throw StoreError(path(), "running the query", SQLITE_READONLY,
                     fmt::format("`hilstand query` only reads: a statement beginning {} is refused (SELECT, WITH, "
                                 "VALUES, TABLE, EXPLAIN or SHOW; nothing was changed)",
                                 keyword.empty() ? std::string("with nothing") : keyword));
  }
  const std::chrono::milliseconds limit = timeout.count() > 0 ? timeout : kDefaultQueryTimeout;
  conn_->prepare("BEGIN READ ONLY", "beginning the read-only transaction")->step();
  struct Rollback {
    SqlConnection& c;
    bool done = false;
    ~Rollback() {
      if (done) return;
      try {
        c.prepare("ROLLBACK", "ending the read-only transaction")->step();
      } catch (const StoreError&) {  // the connection is gone; so is the transaction
      }
    }
  } rollback{*conn_};
  conn_->prepare(fmt::format("SET LOCAL statement_timeout = {}", limit.count()), "setting the statement timeout")
      ->step();
  try {
    auto s = conn_->prepare_streaming(sql, "running the query");
    stream(*s, sink);
  } catch (const StoreError& e) {
    if (!conn_->cancelled(e)) throw;
    throw StoreError(path(), "running the query", SQLITE_INTERRUPT,
                     fmt::format("the server cancelled it after the statement timeout of {} ms ({})", limit.count(),
                                 e.what()));
  }
  conn_->prepare("COMMIT", "ending the read-only transaction")->step();
  rollback.done = true;
}

}  // namespace hilstand::store
