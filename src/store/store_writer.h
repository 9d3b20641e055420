#pragma once
// One writer for many concurrent runs on one results database: one
// connection (a ResultsStore, with its writer lock, creation and interrupted
// marking) and one thread that commits the rows of every run together in
// batched transactions. A run's thread (its 10 Hz loop, its prognosis) hands
// rows to a bounded queue of its own and never waits on SQLite, except to
// keep its unsaved rows under `max_unsaved_s` of run time when the writer is
// behind.
//
// Durability, per run, as ResultsStore's (SCHEMA.md, "Durability"): a run's
// samples, estimates, predictions and parasitic estimates commit when the
// batch spans `batch_interval_s` of that run's time, or `max_batch_wait` of
// wall time, or `max_batch_rows` rows are waiting; an event, a step, a run's
// start and its end commit at once, in the same transaction as every row
// queued before them for that run. A SIGKILL loses under 1 s of any run's
// samples (with the defaults: 0.5 s + one tick, and never more than
// max_unsaved_s, since a run whose rows span that much waits for the commit).
//
// Isolation: each run's rows are written under a savepoint of their own inside
// the shared transaction. A run whose rows fail (a constraint, its queue full)
// loses those rows and is failed alone: its next call throws StoreError, and
// every other run's rows commit as usual. A store-wide failure (disk full,
// I/O error, a commit that fails) fails every open run, so each stops safely.
// Either way the run's end is still written when it is ended, so the file
// says `failed` rather than leaving the run open.
//
// Thread safety: every public member may be called from any thread; calls
// for one run must come from one thread at a time (its loop, or its worker
// when the loop waits for it), as a RunRecorder's are.

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <unordered_map>
#include <variant>
#include <vector>

#include "records/records.h"
#include "store/results_store.h"
#include "store/sqlite.h"

namespace hilstand::store {

struct WriterOptions {
  StoreOptions store;                                    // the connection's (its batch_interval_s is used per run)
  std::chrono::milliseconds max_batch_wait{500};         // wall time a queued row waits at most before a commit
  std::size_t max_batch_rows = 20000;                    // commit early when this many rows wait, all runs together
  std::size_t max_queue_rows = 10000;                    // per run: a run further behind than this fails
  double max_unsaved_s = 0.75;                           // run time a run's uncommitted rows may span before it waits
  std::chrono::milliseconds max_producer_wait{10000};    // a run waiting longer than this for the writer fails
};

// What the writer did since it opened, for benchmarks and status lines.
struct WriterStats {
  std::int64_t rows_committed = 0;    // data rows, events and steps in committed transactions
  std::int64_t commits = 0;           // transactions committed
  std::int64_t failed_commits = 0;    // transactions that failed as a whole (store-wide failures)
  std::int64_t runs_failed = 0;       // runs failed by their own rows or their queue
  std::size_t max_queue_rows = 0;     // the most rows one run had waiting
  std::size_t max_pending_rows = 0;   // the most rows waiting, all runs together
  std::vector<double> commit_ms;      // each transaction's time, BEGIN to COMMIT (fsync included)
};

class StoreWriter {
 public:
  // Opens or creates `path` as ResultsStore does (throws StoreError) and starts the writer thread.
  explicit StoreWriter(std::string path, WriterOptions options = {});
  // Commits everything queued, writes nothing more and joins the thread.
  // Runs not ended stay open in the file (the next open marks them interrupted).
  ~StoreWriter();
  StoreWriter(const StoreWriter&) = delete;
  StoreWriter& operator=(const StoreWriter&) = delete;

  const std::string& path() const { return path_; }
  const OpenReport& open_report() const { return store_->open_report(); }

  // Committed before they return (throw StoreError when they cannot be).
  std::int64_t create_campaign(const CampaignHeader& campaign);
  std::int64_t begin_run(const RunHeader& header);

  // Queued; commit with the next batch. Throw StoreError when the run has
  // failed (its rows, its queue, the store), when its queue is full, or when
  // it waited max_producer_wait for the writer.
  void add_sample(std::int64_t run_id, const SampleRow& row);
  void add_estimate(std::int64_t run_id, const EstimateRow& row);
  void add_prediction(std::int64_t run_id, const PredictionRow& row);
  void add_parasitic(std::int64_t run_id, const ParasiticRow& row);
  // Committed before they return, with every row queued before them for the run.
  void add_event(std::int64_t run_id, const EventRow& event);
  void add_step(std::int64_t run_id, const StepRow& step);
  // As add_event, but returns at once: the event commits at once all the
  // same (the writer does not wait for a batch), and flush() or end_run()
  // waits for it. For a loop that serves many runs and must not wait on one.
  void post_event(std::int64_t run_id, const EventRow& event);
  void post_step(std::int64_t run_id, const StepRow& step);
  // Returns when every row queued for the run is in the database; throws StoreError when some never will be.
  void flush(std::int64_t run_id);
  // Commits the run's queued rows and its end. When it returns normally,
  // every row handed over for the run is in the database. A run that lost
  // rows is still ended (as `failed` when `outcome` says completed, the
  // reason saying why) and then StoreError is thrown, so its outcome is never
  // reported as complete. Throws StoreError also when the end cannot be written.
  // `kind` says why as a kind (records.h); the tests' own runs may leave it kNone.
  void end_run(std::int64_t run_id, RunOutcome outcome, const std::string& reason,
               std::chrono::system_clock::time_point ended_at, const std::string& cycler_serial = {},
               EndKind kind = EndKind::kNone);

  WriterStats stats() const;

 private:
  struct End {
    RunOutcome outcome;
    EndKind kind;
    std::string reason;
    std::chrono::system_clock::time_point ended_at;
    std::string cycler_serial;  // empty: not known
  };
  using Op = std::variant<SampleRow, EstimateRow, PredictionRow, ParasiticRow, EventRow, StepRow, End>;
  struct Run {
    std::int64_t id = 0;
    std::optional<std::int64_t> live_analysis;  // written by the writer thread only
    std::deque<Op> queue;
    std::uint64_t queued = 0;   // ops handed over
    std::uint64_t durable = 0;  // of those, ops committed (or settled by a failure)
    std::optional<double> oldest_unsaved_s;  // run time of the oldest op not yet committed
    std::optional<double> oldest_queued_s;   // of the oldest op still in the queue
    std::optional<StoreError> error;         // set once rows were lost: every later call throws it
    bool end_queued = false;                 // end_run was called: no more rows
    bool ended = false;                      // its end is committed: the run is removed
  };
  struct Control {  // a campaign or a run header, written by the writer thread
    std::variant<CampaignHeader, RunHeader> header;
    std::optional<std::int64_t> id;
    std::optional<std::int64_t> live_analysis;  // a run's
    std::optional<StoreError> error;
    bool done = false;
  };

  // Adds one op to the run's queue, waiting while its unsaved rows span max_unsaved_s; returns its sequence number.
  std::uint64_t enqueue(std::int64_t run_id, Op op, double time_s, bool urgent);
  void wait_durable(std::int64_t run_id, std::uint64_t seq);  // throws the run's error
  std::int64_t control(std::variant<CampaignHeader, RunHeader> header);
  Run& run_locked(std::int64_t run_id);  // throws StoreError for a run this writer does not know
  [[noreturn]] void throw_run_error(const Run& run) const;
  void loop();
  struct Batch;
  void write_batch(Batch& batch);  // on the writer thread, without the lock

  std::string path_;
  WriterOptions options_;
  std::unique_ptr<ResultsStore> store_;  // the connection; touched by the writer thread only once it runs
  struct Statements;
  std::unique_ptr<Statements> statements_;

  mutable std::mutex mutex_;
  std::condition_variable work_cv_;  // the writer waits here for rows or requests
  std::condition_variable done_cv_;  // runs wait here for their commits
  std::unordered_map<std::int64_t, std::unique_ptr<Run>> runs_;
  std::deque<Control*> controls_;
  std::size_t pending_rows_ = 0;  // queued, all runs
  std::optional<std::chrono::steady_clock::time_point> oldest_pending_at_;  // when the oldest queued row arrived
  bool urgent_ = false;  // someone waits for a commit
  bool stopping_ = false;
  WriterStats stats_;
  std::thread thread_;  // last: started once everything above exists
};

}  // namespace hilstand::store
