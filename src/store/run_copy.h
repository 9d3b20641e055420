#pragma once
// Copying runs from one results file into another store, keyed on their
// UUIDs: the one copy behind `hilstand merge` (into a results file, or into
// the lab store) and the forwarder (a stand's journal to the lab store).
//
// The source is read through the Journal (one snapshot per pass). What the
// target holds of each run is its own to say (RunTarget::find_run): the lab
// store keeps each row's journal rowid and so knows how far a run came; a
// results file takes a run whole, in one transaction, so a run it has is
// complete. A pass copies, for each run the target lacks or has in part:
// its campaign (by UUID), its header and input files (with the live analysis
// the target's trigger makes), its other analyses, then its rows table by
// table in rowid order from where the target stopped, in transactions of a
// bounded number of rows shared by many runs, and its end (outcome, reason)
// only in the transaction that takes its last rows, so a target never shows
// a run ended with rows missing. A failed transaction is rolled back whole
// and the next pass starts again from the target's marks.

#include <cstdint>
#include <functional>
#include <limits>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "records/records.h"
#include "store/journal.h"

namespace hilstand::store {

// The marks of a run on a target: the highest source rowid it holds of each
// of kRowTables, in that order, then the highest step_index it holds (-1: none).
using CopyMarks = std::vector<std::int64_t>;
inline constexpr std::size_t kStepMark = kRowTables.size();
CopyMarks no_marks();

// A row as a target inserts it: the columns, in table order, and their values.
struct RowValues {
  std::vector<std::string_view> columns;
  std::vector<Value> values;
};
// A run's header: every column of `run` but its id and those written at its
// end, with campaign_id the target's.
RowValues run_header(const Record& run, std::optional<std::int64_t> campaign);
// A campaign: every column but its id.
RowValues campaign_row(const Record& campaign);

// Where runs are copied to. Every call but begin() runs inside a transaction
// from begin(); ids are the target's own.
class RunTarget {
 public:
  virtual ~RunTarget() = default;

  class Transaction {
   public:
    virtual ~Transaction() = default;  // rolls back unless committed
    virtual void commit() = 0;
  };
  virtual std::unique_ptr<Transaction> begin(std::string_view operation) = 0;

  // The target's name in messages: a file's path, or a URL without its password.
  virtual std::string describe() const = 0;

  // Whether the target keeps each row's source rowid, and so can take a run
  // in part and say how far it came (the lab store). A target that cannot (a
  // results file) takes each pass in one transaction, every run whole, and
  // any run it has is complete.
  virtual bool resumes() const = 0;

  // A run the target has, by UUID.
  struct FoundRun {
    std::int64_t id = 0;
    std::string experiment_sha256, started_at_utc;  // to tell two runs that share a UUID
    bool end_copied = false;                        // the run's end is there, so all of it is
    CopyMarks marks = no_marks();                   // how far its tables are, when its end is not there
  };
  virtual std::optional<FoundRun> find_run(const std::string& uuid) = 0;

  // The campaign `campaign` (a source row: every described column), the
  // target's own when its UUID is there, else a copy. Its id, and whether it was copied.
  virtual std::pair<std::int64_t, bool> campaign(const Record& campaign) = 0;

  // Writes a run's header: every column of `run` but its id and its end, the
  // campaign the target's; and the files it read. The target's trigger makes
  // its live analysis. Returns the run's id.
  virtual std::int64_t add_run(const Record& run, std::optional<std::int64_t> campaign,
                               const std::vector<StoredInput>& inputs) = 0;

  // The target's id of the run's analysis `a`: the live one (made with the
  // run) gets `a`'s settings, byte for byte; a re-analysis is copied unless
  // the run has one of its name.
  virtual std::int64_t analysis(std::int64_t run, const AnalysisRecord& a) = 0;

  // Takes rows of one of kRowTables for one run, in the source's rowid order.
  class RowSink {
   public:
    virtual ~RowSink() = default;
    // `analysis` is the target's id for the row's analysis (nullopt: none).
    virtual void add(const JournalRow& row, std::optional<std::int64_t> analysis) = 0;
    virtual void finish() = 0;  // writes what add() may have held back
  };
  virtual std::unique_ptr<RowSink> rows(ExportTable table, std::int64_t run) = 0;

  virtual void add_step(std::int64_t run, const StepRow& step) = 0;

  // The run's end: outcome, reason, end kind, end time and cycler serial of `end`.
  virtual void end_run(std::int64_t run, const JournalRun& end) = 0;
};

struct CopyOptions {
  // Data rows per target transaction (many runs share one): bounds the
  // memory of one transaction and how much a failed one sends again. Both
  // bounds apply to a target that resumes only.
  std::int64_t max_rows_per_transaction = std::numeric_limits<std::int64_t>::max();
  // Target transactions per pass: bounds how long one source snapshot is held
  // (it keeps SQLite from checkpointing); a backlog takes several passes.
  int max_transactions_per_pass = std::numeric_limits<int>::max();
  // Runs are taken whole (merge): a run still running in the source is
  // refused while `source_writer_alive`, and copied as interrupted when its
  // writer died. Without it (forwarding) a running run is copied as far as it
  // has come and its end follows when the source has it.
  bool whole_runs = false;
  bool source_writer_alive = false;
  // Told of every run a pass has on the target: its source id and whether its end is there.
  std::function<void(std::int64_t source_run, bool end_copied)> on_run = {};
};

// What one pass did.
struct CopyPass {
  std::int64_t rows = 0;          // data rows committed on the target (a run's steps not counted)
  std::int64_t runs_created = 0;  // runs new to the target
  std::int64_t runs_present = 0;  // runs the target had whole already
  std::int64_t runs_ended = 0;    // runs whose end reached the target in this pass
  std::int64_t campaigns_created = 0, campaigns_present = 0;
  bool caught_up = false;         // everything the source had committed at the pass's start is on the target
};

// A source run and how much of it the target holds (after the last pass).
struct RunCopyState {
  std::int64_t source_run_id = 0;
  std::string uuid;
  RunOutcome outcome = RunOutcome::kRunning;  // in the source
  std::int64_t rows_behind = 0;   // committed in the source, not yet on the target
  bool end_copied = false;        // the run has ended and the target has its end
};

class RunCopier {
 public:
  // Reads from `source`, writes to `target`; both outlive the copier.
  RunCopier(Journal& source, RunTarget& target, CopyOptions options);
  ~RunCopier();
  RunCopier(const RunCopier&) = delete;
  RunCopier& operator=(const RunCopier&) = delete;

  // Copies what the source has committed, within the options' bounds.
  // Throws (StoreError, or the target's error) when either side fails: what
  // was committed before stays, and the next pass goes on from the target's
  // marks (a new copier reads them again).
  CopyPass pass();

  // Every source run and how far behind the target is, from the source and
  // the marks of the last pass (no target round trip).
  std::vector<RunCopyState> state();

 private:
  struct Run;
  // A transaction on the target; none while the whole pass is one.
  std::unique_ptr<RunTarget::Transaction> begin(std::string_view operation);
  Run& run_for(const JournalRun& jr, CopyPass& pass);
  void map_analyses(Run& run);
  std::int64_t copy_table(Run& run, std::size_t t, std::int64_t budget, CopyMarks& marks);

  Journal& source_;
  RunTarget& target_;
  CopyOptions options_;
  std::map<std::int64_t, Run> runs_;                // by source run id
  std::map<std::int64_t, std::int64_t> campaigns_;  // source campaign id -> target's
  std::int64_t resume_at_ = 0;  // the source run the next pass starts with (round robin)
  bool in_pass_transaction_ = false;
};

}  // namespace hilstand::store
