#pragma once
// What the live view shows, read from the results database while runs write
// it: an overview of every run (state, elapsed and remaining time, pack
// voltages, the latest verdict and probability of completion, the parasitic
// load detected and its estimate, alarms) and, per run, the rows of the
// report's figures as they grow. No sockets and no threads: the server calls
// it from its own thread, on its own read-only connection (the file is in
// WAL mode, so reading never holds back the run's writes).
//
// Each poll reads only the rows committed since the last one (by rowid,
// store::ResultsReader::rows_after), so its cost follows the rate rows are
// written, not the size of the file. A run in progress is kept in memory
// from its first row; a finished run is loaded when a page asks for it.

#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "store/results_reader.h"

namespace hilstand::web {

struct FeedOptions {
  std::size_t max_rows_per_poll = 50000;   // per table; the rest is read by the next poll
  std::size_t max_finished_runs = 200;     // the overview lists at most this many ended runs, the latest
  bool can_stop = false;                   // the page offers Stop (hilstand run) or not (hilstand serve)
  std::string served_by = "hilstand";      // shown on the page
};

struct FeedUpdate {
  std::optional<std::string> overview;  // the overview's JSON, when anything in it changed
  // Per run with new rows (and wanted by the caller): the JSON of those rows.
  std::vector<std::pair<std::int64_t, std::string>> rows;
};

class LiveFeed {
 public:
  // Opens `db_path` read-only and loads every run in progress. Throws
  // store::StoreError (or InputError) when the file is not a hilstand database.
  explicit LiveFeed(const std::string& db_path, FeedOptions options = {});
  ~LiveFeed();
  LiveFeed(const LiveFeed&) = delete;
  LiveFeed& operator=(const LiveFeed&) = delete;

  // Reads what was committed since the last poll. `wanted(run_id)` says for
  // which runs the new rows are turned into JSON (someone is watching them).
  FeedUpdate poll(const std::function<bool(std::int64_t)>& wanted = {});

  std::string overview_json() const;
  // Everything of a run read so far (its header, plan, rows), loading it on
  // first use; nullopt when the database has no such run.
  std::optional<std::string> run_json(std::int64_t run_id);
  // The run's outcome as the page shows it (a run the file says is running
  // but that no process writes is interrupted); nullopt for no such run.
  std::optional<RunOutcome> state(std::int64_t run_id) const;

 private:
  struct Model;  // a run's rows, in live_feed.cc

  void refresh_runs();
  Model& load(const store::RunStatus& status);
  void apply(store::FollowedRows&& rows, std::map<std::int64_t, bool>& touched);

  std::string db_path_;
  FeedOptions options_;
  std::unique_ptr<store::ResultsReader> reader_;
  store::RowMarks marks_;
  std::vector<store::RunStatus> runs_;
  // The run_summary of each ended run without a model (its duration, R_p
  // estimate, first unsafe verdict), read again only when a run has ended.
  std::map<std::int64_t, store::RunSummary> summaries_;
  std::size_t summarised_ended_ = 0;
  bool writer_active_ = false;
  std::map<std::int64_t, std::unique_ptr<Model>> models_;
  struct Plans;
  std::unique_ptr<Plans> plans_;
  std::string last_overview_;
};

}  // namespace hilstand::web
