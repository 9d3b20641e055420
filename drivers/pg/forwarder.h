#pragma once
// Forwarding a stand's local journal (an SQLite results database) to the lab
// store on PostgreSQL, exactly once.
//
// A stand never depends on the server: its runs are written to the journal
// as ever (ResultsStore / StoreWriter, durable on commit), and the forwarder
// copies what the journal has committed to the server, run by run, table by
// table, in journal rowid order. Each forwarded row carries its journal rowid
// (`source_rowid`, unique per run on the server), and how far a run's table
// has come is that column's maximum on the server, read back after every
// reconnect: the mark is committed with the rows, so a transaction that
// failed, or whose COMMIT was never acknowledged, is simply sent again from
// where the server says it stopped. A run's end (its outcome) is forwarded
// only in the transaction that forwards its last rows, so the server never
// shows a run ended with rows missing. Runs are matched by UUID, campaigns
// likewise; ids are the server's own.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "pg/pg_connection.h"
#include "store/journal.h"
#include "store/run_copy.h"

namespace hilstand::pg {

struct ForwardOptions {
  // Data rows per server transaction (many runs share one): bounds the
  // memory of one COPY and how much one failed transaction sends again.
  std::size_t max_rows_per_transaction = 50000;
  // Server transactions per pass: bounds how long one journal snapshot is
  // held (it keeps SQLite from checkpointing); a backlog takes several passes.
  int max_transactions_per_pass = 20;
  ConnectOptions connect;
};

// What one pass did (its campaign and present-run counts stay 0: a journal's
// runs are each the forwarder's to copy), and how far behind the server is
// for each journal run: the copy's own (store/run_copy.h).
using ForwardPass = store::CopyPass;
using RunForwardState = store::RunCopyState;

class Forwarder {
 public:
  // Opens nothing yet: the journal and the server are opened by the first
  // pass (and the server again after any failure).
  Forwarder(std::string journal_path, std::string url, ForwardOptions options = {});
  ~Forwarder();
  Forwarder(const Forwarder&) = delete;
  Forwarder& operator=(const Forwarder&) = delete;

  // Forwards what the journal has committed, in transactions of at most
  // max_rows_per_transaction rows, until nothing is left. Throws StoreError
  // (PgError for the server) when the journal or the server fails; what was
  // committed before stays, and the next pass reconnects and goes on from the
  // server's marks.
  ForwardPass pass();

  // Every journal run and how far behind the server is, from the journal and
  // the marks of the last successful pass (no server round trip).
  std::vector<RunForwardState> state();

  const std::string& journal_path() const { return journal_path_; }
  const std::string& url_for_messages() const { return display_url_; }

 private:
  void open();
  // Forgets the server connection and what it said (the next pass reads the marks again).
  void reset();

  std::string journal_path_;
  std::string url_;
  std::string display_url_;
  ForwardOptions options_;
  std::unique_ptr<store::Journal> journal_;  // one snapshot per pass; writes the forwarding notes only
  std::unique_ptr<Connection> pg_;
  std::unique_ptr<store::RunTarget> target_;  // on pg_
  std::unique_ptr<store::RunCopier> copier_;  // journal_ to target_; its marks valid for one server connection
};

// Counters of a BackgroundForwarder, for progress lines and benchmarks.
struct ForwarderStatus {
  bool connected = false;         // the last pass reached the server
  bool caught_up = false;         // and left nothing behind
  std::int64_t rows_forwarded = 0;
  std::int64_t passes = 0;
  std::int64_t failed_passes = 0;
  std::string last_error;         // of the last failed pass; empty after a good one
  std::chrono::steady_clock::time_point last_success{};
};

// A Forwarder on a thread of its own: a pass every `interval`, and after a
// failure again after a back-off (doubling up to max_backoff), so a server
// outage costs nothing but lag and the journal catches up by itself.
class BackgroundForwarder {
 public:
  BackgroundForwarder(std::string journal_path, std::string url, ForwardOptions options = {},
                      std::chrono::milliseconds interval = std::chrono::milliseconds(200),
                      std::chrono::milliseconds max_backoff = std::chrono::seconds(2));
  ~BackgroundForwarder();  // stops the thread (without draining)
  BackgroundForwarder(const BackgroundForwarder&) = delete;
  BackgroundForwarder& operator=(const BackgroundForwarder&) = delete;

  ForwarderStatus status() const;
  // Passes until one is caught up with every run's end on the server, or the
  // deadline. True when caught up.
  bool drain(std::chrono::steady_clock::time_point deadline);
  // Wakes the thread for a pass now (a run ended, say).
  void poke();
  std::vector<RunForwardState> state();

 private:
  void loop();

  Forwarder forwarder_;
  std::chrono::milliseconds interval_, max_backoff_;
  mutable std::mutex mu_;
  std::mutex forwarder_mu_;  // the Forwarder: the loop's during a pass, state()'s between
  std::condition_variable cv_;  // wakes the loop
  std::condition_variable done_cv_;  // a pass ended
  bool stop_ = false;
  bool poked_ = false;
  bool all_ended_forwarded_ = false;
  ForwarderStatus status_;
  std::thread thread_;
};

}  // namespace hilstand::pg
