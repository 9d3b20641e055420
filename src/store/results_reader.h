#pragma once
// The reading side of the results database: `hilstand runs`, `show`, `export`
// and `query`, `report`, `metrics` and `reprocess`, through the engine-neutral
// SqlConnection (SQLite here, PostgreSQL in drivers/pg). Every SQLite
// connection here is SQLITE_OPEN_READONLY with PRAGMA query_only, so nothing it runs can change the file; it works while a run is
// writing (WAL), and keeps each read transaction as short as one statement so
// the writer's checkpoints are not held back.

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <ostream>
#include <string>
#include <string_view>
#include <vector>

#include "common/verdict.h"
#include "records/records.h"
#include "store/sql_connection.h"
#include "store/sqlite.h"

namespace hilstand::store {

struct QueryResult {
  std::vector<std::string> columns;
  std::vector<std::vector<Value>> rows;
};

// Receives a query's rows one at a time, as they are stepped, so a query over
// millions of rows holds one row in memory (ResultsReader::query).
class RowSink {
 public:
  virtual ~RowSink() = default;
  virtual void columns(const std::vector<std::string>& names) = 0;
  virtual void row(const std::vector<Value>& values) = 0;
  virtual void end() {}
};

// One episode of a parasitic load in an analysis (schema version 4): a load
// that comes and goes is several episodes, numbered from 1 in time order.
struct ParasiticEpisode {
  int episode = 0;
  double first_time_s = 0;
  double last_time_s = 0;
  std::optional<double> R_p_ohm;  // the episode's last median estimate
};

// One line of `hilstand runs`: the run_summary view.
struct RunSummary {
  std::int64_t id = 0;
  std::optional<std::int64_t> campaign_id;
  std::optional<std::int64_t> campaign_position;
  std::string name;
  RunOutcome outcome = RunOutcome::kRunning;
  std::string reason;
  std::string started_at_utc;
  std::string ended_at_utc;  // empty while running or when interrupted
  std::optional<std::int64_t> seed;
  std::optional<double> duration_s;  // run time of the last sample
  std::int64_t sample_count = 0;
  std::optional<double> final_soc;  // the lowest pack SOC at the last estimate
  std::optional<double> first_unsafe_time_s;
  std::optional<double> first_detection_time_s;
  std::optional<double> cutoff_time_s;
  std::optional<double> rp_estimate_ohm;  // the latest episode's last median R_p estimate
  std::vector<ParasiticEpisode> rp_episodes;  // the live analysis's, in order; empty when none was recorded
  // Whose run it is (schema version 7 on; empty before): where it ran.
  std::string uuid, stand_host, stand_identity, cycler_serial;
  std::optional<std::int64_t> channel;
};

// Which runs ResultsReader::list_runs gives; an empty field takes every run.
struct RunFilter {
  std::string host = {};   // stand_host equal to it
  std::string stand = {};  // cycler_serial equal to it, or a part of stand_identity (the stand and its address)
  // started_at_utc at or after it: a date (2026-12-01) or a UTC time (2026-12-01T08:00:00Z).
  std::string since = {};
};
// Throws InputError naming --since and the form when `since` is not a date or UTC time as above.
void check_since(const std::string& since);

// One analysis of a run (the analysis_summary view): the live one the runner
// made, or a re-analysis (hilstand reprocess).
struct AnalysisSummary {
  std::int64_t id = 0;
  std::int64_t run_id = 0;
  std::string name;
  AnalysisKind kind = AnalysisKind::kLive;
  std::string created_at_utc;
  std::string hilstand_version;
  std::string settings_json;
  std::int64_t estimate_count = 0, prediction_count = 0, parasitic_count = 0;
  std::optional<double> final_soc;
  std::optional<double> first_unsafe_time_s;
  std::optional<double> first_detection_time_s;
  std::optional<double> rp_estimate_ohm;
};

struct RunDetails {
  RunSummary summary;
  EndKind end_kind = EndKind::kNone;  // runs.end_kind (schema version 8); kInterrupted for a dead writer's run
  std::string experiment_path;
  std::string experiment_sha256;
  std::string hilstand_version;
  std::string stand_identity;
  std::string settings_json;
  // Rows of the live analysis; event_count counts the run's events and the live analysis's.
  std::int64_t estimate_count = 0, prediction_count = 0, parasitic_count = 0, event_count = 0;
  QueryResult events;  // time_s, kind, detail: the run's and the live analysis's
  QueryResult steps;   // a procedure run's steps (the steps table); no rows for a profile replay
  std::vector<AnalysisSummary> analyses;  // every analysis of the run, live first
};

// The runs row of one run, with its campaign's name (ResultsReader::run).
struct RunsRow {
  std::int64_t id = 0;
  std::optional<std::int64_t> campaign_id, campaign_position;
  std::string campaign_name;  // empty when the run is in no campaign
  std::string experiment_name, experiment_path, experiment_text, experiment_sha256;
  std::string hilstand_version, stand_identity;
  std::string started_at_utc;
  std::optional<std::string> ended_at_utc;  // nullopt while running, or interrupted and not yet marked
  RunOutcome outcome = RunOutcome::kRunning;  // as stored: a dead writer's run still says kRunning here
  EndKind end_kind = EndKind::kNone;          // schema version 8; kNone for the runs before
  std::string reason;
  std::string settings_json;
  std::optional<std::int64_t> seed;
  // Schema version 7 (a run migrated from before it has a UUID and empty host and serial).
  std::string uuid, stand_host, cycler_serial;
  std::optional<std::int64_t> channel;
};

// One file a run read (run_inputs with its input_files content).
struct StoredInput {
  InputFile file;      // role, the path as the run used it, the bytes
  std::string sha256;  // of the bytes, lowercase hex
};

// A campaign and its runs, in campaign order (position, then id).
struct CampaignRecord {
  std::int64_t id = 0;
  std::string name;
  std::vector<std::int64_t> run_ids;
  // The rest of its row: the campaign file as read, and (schema version 7) its UUID.
  std::string file_path, file_text, file_sha256, created_at_utc, notes, uuid;
};

enum class ExportTable { kSamples, kEvents, kEstimates, kPredictions, kParasitic, kSteps };
std::optional<ExportTable> parse_export_table(std::string_view name);  // "samples", ..., "parasitic", "steps"

// Following runs while they are written (drivers/web, the live view): rows
// by rowid, so a reader that keeps the last rowid it read of each table reads
// only what was committed since. Rowids only grow while a run writes (rows are
// never deleted), and a run's rows of one table are in time order by rowid.
struct RowMarks {  // the last rowid read of each table; 0 before any
  std::int64_t samples = 0, estimates = 0, predictions = 0, parasitic = 0, events = 0;
};

template <typename Row>
struct RunRow {
  std::int64_t run_id = 0;
  Row row;
};

// New rows of the runs and of their live analyses, each table in rowid order.
struct FollowedRows {
  std::vector<RunRow<SampleRow>> samples;
  std::vector<RunRow<EstimateRow>> estimates;
  std::vector<RunRow<PredictionRow>> predictions;
  std::vector<RunRow<ParasiticRow>> parasitic;
  std::vector<RunRow<EventRow>> events;  // the run's own and its live analysis's
  bool more = false;  // a table gave as many rows as it was allowed: more are waiting
};

// A run's row as the live view shows it: no experiment text, the profile's
// length from its settings.
struct RunStatus {
  std::int64_t id = 0;
  std::optional<std::int64_t> campaign_id, campaign_position;
  std::string name;
  RunOutcome outcome = RunOutcome::kRunning;  // as stored
  std::string reason;
  std::string started_at_utc;
  std::optional<std::string> ended_at_utc;
  double profile_end_s = kNoValue;  // settings_json's profile_end_s; kNoValue when not recorded
};

class ResultsReader {
 public:
  // Opens an existing database read-only. Refuses a missing file, another
  // program's database and a newer schema (StoreError, saying what to do). An
  // older hilstand schema is first migrated on a short-lived writing
  // connection, then reopened read-only.
  explicit ResultsReader(std::string path);
  // Reads through `connection`, already opened for reading (open_for_reading,
  // or pg::open_for_reading for PostgreSQL). Every read but the follow reads
  // works on either engine; those are SQLite-only (StoreError on PostgreSQL).
  explicit ResultsReader(std::unique_ptr<SqlConnection> connection);
  ~ResultsReader();
  ResultsReader(const ResultsReader&) = delete;
  ResultsReader& operator=(const ResultsReader&) = delete;

  // The database as messages name it: the file, or the URL without its password.
  const std::string& path() const { return conn_->name(); }
  SqlEngine engine() const { return conn_->engine(); }

  std::vector<RunSummary> list_runs(const RunFilter& filter = {});
  std::optional<RunDetails> show_run(std::int64_t run_id);  // nullopt when there is no such run
  // A stand's journal of runs into a lab store notes which runs the server
  // has: run id -> where, and whether the run's end is there too. Empty for
  // any other SQLite file, and on PostgreSQL itself.
  struct Forwarded {
    std::string target;
    bool end_forwarded = false;
  };
  std::map<std::int64_t, Forwarded> forwarding();
  // The runs still being written (outcome running), by channel then id: the
  // latest committed sample and prediction of each (at most half a second
  // behind the run: the store's batch). Columns run, channel, name,
  // run_time_s, pack1_v, pack2_v, relay_ohm, verdict, probability_complete.
  QueryResult active_runs();
  // Every row of one table for one run, ordered by time, without the run_id
  // and analysis_id columns. Estimates, predictions and parasitic estimates
  // are the analysis `analysis_id`'s (nullopt: the live one); events are the
  // run's and that analysis's.
  QueryResult export_table(std::int64_t run_id, ExportTable table,
                           std::optional<std::int64_t> analysis_id = std::nullopt);
  std::vector<AnalysisSummary> list_analyses(std::int64_t run_id);  // live first, then by id
  // The analysis `id_or_name` of run `run_id`: an analysis id, or a name within
  // the run; empty: the live one. Throws InputError naming the database and
  // the run when there is none (or the id is another run's).
  AnalysisSummary find_analysis(std::int64_t run_id, std::string_view id_or_name);
  // One SQL statement of the user's. A statement that would write is refused
  // before it runs, and the connection could not write anyway (query_only);
  // a statement whose first keyword is PRAGMA is refused, and the authorizer
  // denies every pragma but those that describe the schema (pragma_table_info
  // and the like), whatever their case or form. Throws StoreError.
  QueryResult query(std::string_view sql);
  // The same, handing each row to `sink` as it is stepped (nothing is held).
  // `stop`, when given, is asked every few thousand steps of SQLite's virtual
  // machine; true interrupts the statement (StoreError with SQLITE_INTERRUPT).
  //
  // On PostgreSQL the statement runs inside BEGIN READ ONLY with SET LOCAL
  // statement_timeout = `timeout` (kDefaultQueryTimeout when zero), so the
  // server refuses a write and cancels a runaway query; a cancelled query is
  // the same StoreError with SQLITE_INTERRUPT. `stop` is not asked there.
  void query(std::string_view sql, RowSink& sink, const std::function<bool()>& stop = {},
             std::chrono::milliseconds timeout = std::chrono::milliseconds(0));
  static constexpr std::chrono::milliseconds kDefaultQueryTimeout = std::chrono::minutes(10);

  // Typed reads of one run's rows (results_reader_rows.cc), for the report and
  // reprocess. A NULL number is kNoValue; stored text (outcome, event kind,
  // verdict) is parsed here, and text this hilstand does not know is a
  // StoreError naming the table, the column, the rowid and the value. Rows
  // come in a defined order, ties broken by rowid (the order they were written).
  //
  // The run's row. Throws InputError naming the database when there is no such run.
  RunsRow run(std::int64_t run_id);
  std::optional<RunsRow> find_run(std::int64_t run_id);  // nullopt when there is no such run
  // The files the run read, by role then path; empty for a run from before
  // schema version 7. A role this hilstand does not know is a StoreError.
  std::vector<StoredInput> run_inputs(std::int64_t run_id);
  // The campaign and its run ids. Throws InputError naming the database when
  // there is no such campaign.
  CampaignRecord campaign(std::int64_t campaign_id);
  std::optional<CampaignRecord> find_campaign(std::int64_t campaign_id);  // nullopt when there is no such campaign
  // The run's samples in time order, each handed to `each` as it is stepped
  // (one row in memory), or all of them.
  void for_each_sample(std::int64_t run_id, const std::function<void(const SampleRow&)>& each);
  std::vector<SampleRow> samples(std::int64_t run_id);
  // An analysis's estimates in time order, the packs of one time in pack
  // order, as they are stepped: the order of the index, so nothing is sorted.
  // kSocOnly reads time, pack, soc and soc_std and leaves the rest kNoValue
  // (what the report draws, at about half the cost per row).
  enum class EstimateColumns { kAll, kSocOnly };
  void for_each_estimate(std::int64_t analysis_id, const std::function<void(const EstimateRow&)>& each,
                         EstimateColumns columns = EstimateColumns::kAll);
  // An analysis's predictions in time order, at one time the string's row
  // (pack NULL) first, then by pack.
  std::vector<PredictionRow> predictions(std::int64_t analysis_id);
  // An analysis's parasitic estimates in time order, as they are stepped
  // (episode 0 where none was recorded).
  void for_each_parasitic(std::int64_t analysis_id, const std::function<void(const ParasiticRow&)>& each);
  // The run's own events (relays, cut-off, state changes) and the analysis
  // `analysis_id`'s (its detections), in time order.
  std::vector<EventRow> events(std::int64_t run_id, std::int64_t analysis_id);

  // Following runs (results_reader_follow.cc). The last rowid of each table now.
  RowMarks last_marks();
  // Rows after `marks` (all runs), at most `limit` per table; `marks` moves
  // past every row read (rows of other analyses are skipped, not returned).
  FollowedRows rows_after(RowMarks& marks, std::size_t limit);
  // One run's rows up to `upto` (inclusive), in time order: what a follower
  // that started at `upto` has not read through rows_after.
  FollowedRows run_rows_upto(std::int64_t run_id, const RowMarks& upto);
  // Every run, by id.
  std::vector<RunStatus> run_statuses();

  // Whether a ResultsStore holds the writer lock now (a run may be in progress).
  // SQLite only (a file lock): false on PostgreSQL, where a run's outcome is shown as stored.
  bool writer_active() const;

 private:
  // The SQLite database of the follow reads and `query`'s guards; a StoreError on PostgreSQL.
  Database& sqlite_only(std::string_view what);
  void query_postgres(std::string_view sql, RowSink& sink, std::chrono::milliseconds timeout);

  std::unique_ptr<SqlConnection> conn_;
  Database* db_ = nullptr;  // conn_'s SQLite database; nullptr on PostgreSQL
};

// Opens an existing hilstand database for reading (read-write when the file
// may be written, so the last connection's close removes -wal and -shm; PRAGMA
// query_only either way), first
// migrating an older schema on a short-lived writing connection. Refuses a
// missing or empty file, another program's database and a newer schema.
std::unique_ptr<Database> open_for_reading(const std::string& path);

// As ResultsReader::list_analyses and find_analysis, on any read connection.
std::vector<AnalysisSummary> list_analyses(SqlConnection& db, std::int64_t run_id);
AnalysisSummary find_analysis(SqlConnection& db, std::int64_t run_id, std::string_view id_or_name);

// Sinks that write rows as they come: CSV and JSON exactly as write_csv and
// write_json; a table aligned on its first `aligned_rows` rows (later rows
// wider than those are printed unaligned rather than held).
std::unique_ptr<RowSink> csv_sink(std::ostream& out);
std::unique_ptr<RowSink> json_sink(std::ostream& out);
std::unique_ptr<RowSink> table_sink(std::ostream& out, std::size_t aligned_rows = 1000);

// Output formats shared by the commands. NULL is empty in CSV and a table, null in JSON.
void write_csv(const QueryResult& r, std::ostream& out);
void write_json(const QueryResult& r, std::ostream& out);   // an array of objects, one per row
void write_table(const QueryResult& r, std::ostream& out);  // aligned columns for a terminal
std::string format_value(const Value& v);                   // numbers with enough digits to round-trip

}  // namespace hilstand::store
