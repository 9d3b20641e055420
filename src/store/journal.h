#pragma once
// A results file as the copy of runs reads it (store/run_copy.h: the
// forwarder of a stand's journal to the lab store, and `hilstand merge`), and
// the forwarder's notes in it of what was forwarded. The copy asks these
// questions and its targets keep their own SQL; every SQLite statement of the
// source side is here.
//
// The reads go through one read-only connection, the typed reads of
// ResultsReader where it has them (a run's row, its campaign, its inputs);
// a ReadTransaction from snapshot() holds one snapshot of the file across
// many. The `forwarding` notes (schema version 7) are written on a second
// connection, opened the first time a note is written.

#include <array>
#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "records/records.h"
#include "store/results_reader.h"
#include "store/sqlite.h"
#include "store/tables.h"

namespace hilstand::store {

// The tables of a run's rows that are forwarded row by row with their rowids,
// in the order they are forwarded. (A run's steps go by step_index: steps_after.)
inline constexpr std::array<ExportTable, 5> kRowTables = {ExportTable::kSamples, ExportTable::kEvents,
                                                          ExportTable::kEstimates, ExportTable::kPredictions,
                                                          ExportTable::kParasitic};

// One of those tables: its name and its columns but run_id, from its
// description (store/tables.h), in the order a JournalRow holds them.
struct RowTable {
  std::string_view name;
  std::vector<std::string_view> columns;
  int analysis_column = -1;  // index in `columns` of analysis_id; -1 for samples, which have none
  // The columns as a statement lists them: "time_s, set_current_a, ...".
  std::string column_list() const;
};
// The description of one of kRowTables; std::invalid_argument for kSteps.
const RowTable& row_table(ExportTable table);

// One row of a RowTable, its values as SQLite stores them (NULL, integer,
// real or text), for a copy that keeps every value as it is.
struct JournalRow {
  std::int64_t rowid = 0;
  std::vector<Value> values;                // row_table(t).columns, in that order
  std::optional<std::int64_t> analysis_id;  // the analysis_id column; nullopt when NULL or the table has none
};

// A row of a record table (campaigns, runs), every column its description
// (store/tables.h) names, in that order, with the values as SQLite stores them.
struct Record {
  const Table* table = nullptr;
  std::vector<Value> values;
  // The value of `column`; std::invalid_argument for a column the table lacks.
  const Value& at(std::string_view column) const;
  std::string text(std::string_view column) const;  // "" for NULL
};

// A journal run as it stands now: what its end is, once it has one.
struct JournalRun {
  std::int64_t id = 0;
  std::string uuid;
  RunOutcome outcome = RunOutcome::kRunning;
  EndKind end_kind = EndKind::kNone;
  std::string reason;
  std::optional<std::string> ended_at_utc;  // nullopt while running
  std::string cycler_serial;                // known once the stand was prepared, written with the run's end
};

// One analysis of a run: its row of the analyses table.
struct AnalysisRecord {
  std::int64_t id = 0;
  std::string name;
  AnalysisKind kind = AnalysisKind::kLive;
  std::string created_at_utc, settings_json, hilstand_version, notes;
};

class Journal {
 public:
  // Opens an existing file read-only, as it is: nothing is migrated (see
  // schema_version). StoreError when it is missing or not an SQLite file.
  explicit Journal(std::string path);
  ~Journal();
  Journal(const Journal&) = delete;
  Journal& operator=(const Journal&) = delete;

  const std::string& path() const;
  // The file's schema version when it was opened (PRAGMA user_version); the
  // reads below need version 7.
  std::int64_t schema_version() const { return schema_version_; }

  // One snapshot of the file for every read below until it is destroyed: a
  // run read as ended in it has all its rows in it too (the writer commits a
  // run's end with its last rows).
  [[nodiscard]] ReadTransaction snapshot();

  // The `forwarding` notes. Notes every run they do not have yet as being
  // forwarded to `target`, its end not yet there; returns how many were new.
  // Writes nothing (and opens no writing connection) when every run has a note.
  std::int64_t note_new_runs(std::string_view target, std::chrono::system_clock::time_point now);
  // Notes how far run `run_id` was forwarded to `target`.
  void note_forwarded(std::int64_t run_id, std::string_view target, bool end_forwarded,
                      std::chrono::system_clock::time_point now);
  // The notes, by run id (ResultsReader::forwarding).
  std::map<std::int64_t, ResultsReader::Forwarded> forwarding();

  // Every run, by id; with `wanted`, only the runs it says yes to (the rest of
  // a row is not read for the others).
  std::vector<JournalRun> runs(const std::function<bool(std::int64_t run_id)>& wanted = {});
  // A run's row (ResultsReader::find_run); nullopt when there is no such run.
  std::optional<RunsRow> run(std::int64_t run_id);
  // A campaign's row (ResultsReader::find_campaign); nullopt when there is none.
  std::optional<CampaignRecord> campaign(std::int64_t campaign_id);
  // The row of `table` (campaigns or runs) whose id is `id`, every described
  // column, to copy as it is; nullopt when there is none.
  std::optional<Record> record(std::string_view table, std::int64_t id);
  // The files the run read with their bytes, by role then path (ResultsReader::run_inputs).
  std::vector<StoredInput> inputs(std::int64_t run_id);
  // The run's analyses, by id (the live one was made with the run, so first).
  std::vector<AnalysisRecord> analyses(std::int64_t run_id);
  // The run's steps with a step_index above `after_index`, by step_index.
  std::vector<StepRow> steps_after(std::int64_t run_id, std::int64_t after_index);

  // Run `run_id`'s rows of `table` (one of kRowTables) with a rowid above
  // `after_rowid`, in rowid order, at most `limit`, each handed to `each` as
  // it is stepped (one row in memory). Returns how many.
  std::int64_t read_rows_after(ExportTable table, std::int64_t run_id, std::int64_t after_rowid, std::int64_t limit,
                               const std::function<void(const JournalRow&)>& each);
  // How many rows read_rows_after would give with no limit.
  std::int64_t count_rows_after(ExportTable table, std::int64_t run_id, std::int64_t after_rowid);

 private:
  explicit Journal(std::unique_ptr<Database> db);
  Database& notes();

  Database* db_;  // the reader's connection, read-only
  std::int64_t schema_version_ = 0;
  std::unique_ptr<ResultsReader> reader_;  // owns db_
  // Prepared once per table, on first use (declared after reader_: finalized before db_ closes).
  std::array<std::unique_ptr<Statement>, kRowTables.size()> rows_after_, count_after_;
  std::unique_ptr<Database> notes_;  // read-write, for the forwarding table only
};

}  // namespace hilstand::store
