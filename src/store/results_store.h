#pragma once
// The writing side of the results database, used by the runner. One
// ResultsStore per process and database: it holds a writer lock (an OFD lock
// on a byte of the database file itself, so it holds through hard links and
// symlinks) so two runners cannot interleave into one file, and so that open
// runs found at start-up are known to be left by a dead process. A new
// database is built under a temporary name and moved into place complete.
// Close other connections to the file in the same process before the store:
// closing its lock descriptor drops the process's POSIX locks on the file.
//
// Durability (see src/store/SCHEMA.md, "Durability"): WAL with
// synchronous=FULL. The run header, its end, and every event are committed at
// once; samples, estimates, predictions and parasitic estimates are buffered
// and committed in one transaction about every `batch_interval_s` of run time,
// so a crash loses at most about that much data and never the run row.

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <unordered_map>
#include <vector>

#include "common/unique_fd.h"
#include "records/records.h"
#include "store/sqlite.h"

namespace hilstand::store {

struct StoreOptions {
  double batch_interval_s = 1.0;        // run time between batch commits
  std::size_t max_batch_rows = 20000;   // commit early when this many rows wait
  // Hard cap on the database size (PRAGMA max_page_count); a write beyond it is
  // SQLITE_FULL, as on a full disk. nullopt: no cap.
  std::optional<std::int64_t> max_size_bytes;
  std::chrono::milliseconds busy_timeout{5000};
};

struct OpenReport {
  int schema_version_found = 0;  // 0 for a new file
  bool created = false;
  bool migrated = false;
  std::vector<std::int64_t> interrupted_runs;  // open runs marked interrupted at this open
  std::string quick_check;  // "ok", or "not needed" when no run had been left open
};

// Whether everything handed to the store reached the database.
struct WriteStatus {
  std::int64_t rows_added = 0;      // data rows given to add_sample/estimate/prediction/parasitic
  std::int64_t rows_committed = 0;  // of those, rows in a committed transaction
  std::int64_t failed_commits = 0;  // batch or event commits that failed since open
  std::string last_error;           // the last failure's message

  std::int64_t rows_pending() const { return rows_added - rows_committed; }
  bool all_committed() const { return rows_pending() == 0; }
};

class ResultsStore {
 public:
  // Opens or creates `path` for writing: checks the application id and schema
  // version (refusing another program's file or a newer schema; migrating an
  // older one), sets WAL and synchronous=FULL, marks runs left open by a dead
  // writer `interrupted` and then runs PRAGMA quick_check. Throws StoreError.
  explicit ResultsStore(std::string path, StoreOptions options = {});
  ~ResultsStore();  // flushes what is buffered; errors there are swallowed (check write_status first)
  ResultsStore(const ResultsStore&) = delete;
  ResultsStore& operator=(const ResultsStore&) = delete;

  const std::string& path() const { return db_->path(); }
  const OpenReport& open_report() const { return report_; }

  std::int64_t create_campaign(const CampaignHeader& campaign);  // committed at once
  std::int64_t begin_run(const RunHeader& header);              // committed at once; outcome "running"

  // Rows of the run's live analysis (the one the runner makes; created with
  // the run by the schema). Buffered. Each may commit the batch (when the batch spans batch_interval_s
  // of run time) and so may throw StoreError; the rows stay buffered for the
  // next attempt, and write_status() says how many are not yet committed.
  void add_sample(std::int64_t run_id, const SampleRow& row);
  void add_estimate(std::int64_t run_id, const EstimateRow& row);
  void add_prediction(std::int64_t run_id, const PredictionRow& row);
  void add_parasitic(std::int64_t run_id, const ParasiticRow& row);

  // Committed at once, in one transaction with every row buffered before it,
  // so the database never holds an event without the samples that led to it.
  // A detection is what the live analysis concluded, so it is recorded as the
  // live analysis's (events.analysis_id); every other kind is the run's.
  void add_event(std::int64_t run_id, const EventRow& event);
  // A procedure step that has ended; committed at once, as events are.
  void add_step(std::int64_t run_id, const StepRow& step);

  // A new analysis of an ended run and all its rows, in one transaction (the
  // buffered rows are committed first): either all of it is in the database
  // or none. Never touches another analysis's rows. Throws StoreError for an
  // unknown run or a name the run already has.
  std::int64_t write_analysis(const AnalysisHeader& header, const AnalysisRows& rows);

  // The id of the run's live analysis; nullopt when there is no such run.
  std::optional<std::int64_t> live_analysis_id(std::int64_t run_id);

  // Commits every buffered row now. Throws StoreError (rows stay buffered).
  void flush();

  // Commits the buffered rows and the run's end in one transaction: when it
  // returns, every row handed to the store for this run is in the database.
  // Throws StoreError when it cannot write; the run then stays open (the
  // runner must report the store failure, never success) and the next
  // ResultsStore to open the file marks it interrupted. `outcome` must not be
  // kRunning.
  // `kind` says why as a kind (records.h); the tests' own runs may leave it kNone.
  void end_run(std::int64_t run_id, RunOutcome outcome, const std::string& reason,
               std::chrono::system_clock::time_point ended_at, const std::string& cycler_serial = {},
               EndKind kind = EndKind::kNone);

  WriteStatus write_status() const { return status_; }

  // The connection, for StoreWriter (store_writer.h), which owns this store
  // and writes through its own statements on its own thread; nothing else may
  // use the store while a StoreWriter owns it.
  Database& database() { return *db_; }

 private:
  struct Buffer;
  void maybe_flush(double time_s);
  void write_buffer();  // inside a transaction
  std::optional<std::int64_t> live_for(std::int64_t run_id);  // live_analysis_id, cached
  void record_failure(const StoreError& e);

  StoreOptions options_;
  UniqueFd lock_fd_;  // holds the writer lock (an OFD lock) while open
  std::unique_ptr<Database> db_;
  OpenReport report_;
  std::unique_ptr<Buffer> buffer_;
  WriteStatus status_;
  std::unordered_map<std::int64_t, std::int64_t> live_analysis_;  // run id -> its live analysis id
};

// Whether a live ResultsStore holds the writer lock on the file at `db_path`
// (by any of its names). Tested without taking the lock, and without opening
// the file where /proc/locks can be read.
bool writer_active(const std::string& db_path);
// The start of the temporary names a database is built under before it is
// moved into place: `<dir>/.<name>.creating-`.
std::string creation_temp_prefix(const std::string& db_path);

// ISO 8601 UTC with milliseconds, e.g. "2026-12-14T17:07:11.250Z".
std::string format_utc(std::chrono::system_clock::time_point t);

}  // namespace hilstand::store
