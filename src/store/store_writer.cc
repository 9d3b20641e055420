#include "store/store_writer.h"

#include <fmt/format.h>

#include <algorithm>
#include <utility>

#include "store/row_writer.h"

namespace hilstand::store {

// The writer thread's statements, prepared once at open.
struct StoreWriter::Statements {
  explicit Statements(Database& db)
      : rows(db),
        savepoint(db, "SAVEPOINT run_rows", "opening a run's savepoint"),
        release(db, "RELEASE run_rows", "releasing a run's savepoint"),
        rollback_to(db, "ROLLBACK TO run_rows", "rolling back a run's rows") {}
  RowWriter rows;
  Statement savepoint, release, rollback_to;
};

// What the writer thread took from the queues for one transaction.
struct StoreWriter::Batch {
  struct Unit {
    Run* run;
    std::deque<Op> ops;
    std::uint64_t seq;                 // the run's `queued` when taken: durable up to here once committed
    std::optional<StoreError> error;   // the run's rows failed (a constraint): they are rolled back
    bool has_end = false;
  };
  std::vector<Unit> units;
  std::deque<Control*> controls;
  std::optional<StoreError> store_error;  // the transaction failed as a whole
  std::size_t rows = 0;
};

namespace {

// Errors of one run's rows (its savepoint is rolled back, the others carry
// on) against errors of the file or the connection, after which nothing in
// the transaction can be trusted. SQLite may roll a whole transaction back on
// SQLITE_FULL, IOERR, BUSY or NOMEM: then there is no transaction left.
bool store_wide(const StoreError& e, const Database& db) {
  if (!db.in_transaction()) return true;
  switch (e.sqlite_code() & 0xff) {
    case 0:  // ours, e.g. "no open run with that id"
    case SQLITE_CONSTRAINT:
    case SQLITE_MISMATCH:
    case SQLITE_RANGE:
    case SQLITE_TOOBIG:
      return false;
    default:
      return true;
  }
}

}  // namespace

StoreWriter::StoreWriter(std::string path, WriterOptions options)
    : path_(std::move(path)), options_(options), store_(std::make_unique<ResultsStore>(path_, options_.store)) {
  statements_ = std::make_unique<Statements>(store_->database());
  thread_ = std::thread([this] { loop(); });
}

StoreWriter::~StoreWriter() {
  {
    const std::lock_guard lock(mutex_);
    stopping_ = true;
  }
  work_cv_.notify_one();
  thread_.join();
  statements_.reset();
  store_.reset();  // closes the connection, then releases the writer lock
}

StoreWriter::Run& StoreWriter::run_locked(std::int64_t run_id) {
  const auto it = runs_.find(run_id);
  if (it == runs_.end()) {
    throw StoreError(path_, fmt::format("writing rows of run {}", run_id), 0,
                     "this writer has no such open run (begin it with this StoreWriter; an ended run takes no rows)");
  }
  return *it->second;
}

void StoreWriter::throw_run_error(const Run& run) const { throw *run.error; }

std::uint64_t StoreWriter::enqueue(std::int64_t run_id, Op op, double time_s, bool urgent) {
  std::unique_lock lock(mutex_);
  Run& r = run_locked(run_id);
  if (r.error) throw_run_error(r);
  if (r.end_queued) throw StoreError(path_, fmt::format("writing rows of run {}", run_id), 0, "the run has ended");
  if (stopping_) throw StoreError(path_, fmt::format("writing rows of run {}", run_id), 0, "the writer is closing");
  // Back-pressure: a run's uncommitted rows never span more than max_unsaved_s
  // of its own time, so a kill loses under that much even when the run goes
  // faster than the writer (virtual time) or the disk stalls.
  const auto deadline = std::chrono::steady_clock::now() + options_.max_producer_wait;
  while (!r.error && r.oldest_unsaved_s && time_s - *r.oldest_unsaved_s >= options_.max_unsaved_s) {
    if (!urgent_) {
      urgent_ = true;
      work_cv_.notify_one();
    }
    if (done_cv_.wait_until(lock, deadline) == std::cv_status::timeout && !r.error && r.oldest_unsaved_s &&
        time_s - *r.oldest_unsaved_s >= options_.max_unsaved_s) {
      r.error = StoreError(path_, fmt::format("writing rows of run {}", run_id), 0,
                           fmt::format("the writer committed nothing of this run for {} ms (the disk is stalled or "
                                       "far too slow for this many runs: use a local disk, or run fewer at once)",
                                       options_.max_producer_wait.count()));
      ++stats_.runs_failed;
    }
  }
  if (r.error) throw_run_error(r);
  if (r.queue.size() >= options_.max_queue_rows) {
    r.error = StoreError(path_, fmt::format("writing rows of run {}", run_id), 0,
                         fmt::format("{} rows of this run wait for the writer (the disk is too slow for this many "
                                     "runs: use a local disk, or run fewer at once)",
                                     r.queue.size()));
    ++stats_.runs_failed;
    throw_run_error(r);
  }
  r.queue.push_back(std::move(op));
  const std::uint64_t seq = ++r.queued;
  ++pending_rows_;
  if (!r.oldest_unsaved_s) r.oldest_unsaved_s = time_s;
  if (!r.oldest_queued_s) r.oldest_queued_s = time_s;
  stats_.max_queue_rows = std::max(stats_.max_queue_rows, r.queue.size());
  stats_.max_pending_rows = std::max(stats_.max_pending_rows, pending_rows_);
  bool wake = false;
  if (!oldest_pending_at_) {
    oldest_pending_at_ = std::chrono::steady_clock::now();
    wake = true;  // the writer sets its wall-time deadline from this
  }
  const bool due = urgent || pending_rows_ >= options_.max_batch_rows ||
                   time_s - *r.oldest_queued_s >= options_.store.batch_interval_s;
  if (due && !urgent_) {
    urgent_ = true;
    wake = true;
  }
  if (wake) work_cv_.notify_one();
  return seq;
}

void StoreWriter::wait_durable(std::int64_t run_id, std::uint64_t seq) {
  std::unique_lock lock(mutex_);
  Run& r = run_locked(run_id);
  if (r.durable < seq && !urgent_) {
    urgent_ = true;
    work_cv_.notify_one();
  }
  done_cv_.wait(lock, [&] { return r.durable >= seq || r.error; });
  if (r.error) throw_run_error(r);
}

void StoreWriter::add_sample(std::int64_t run_id, const SampleRow& row) { enqueue(run_id, row, row.time_s, false); }
void StoreWriter::add_estimate(std::int64_t run_id, const EstimateRow& row) { enqueue(run_id, row, row.time_s, false); }
void StoreWriter::add_prediction(std::int64_t run_id, const PredictionRow& row) {
  enqueue(run_id, row, row.time_s, false);
}
void StoreWriter::add_parasitic(std::int64_t run_id, const ParasiticRow& row) {
  enqueue(run_id, row, row.time_s, false);
}
void StoreWriter::add_event(std::int64_t run_id, const EventRow& event) {
  wait_durable(run_id, enqueue(run_id, event, event.time_s, true));
}
void StoreWriter::add_step(std::int64_t run_id, const StepRow& step) {
  wait_durable(run_id, enqueue(run_id, step, step.ended_s, true));
}

void StoreWriter::post_event(std::int64_t run_id, const EventRow& event) {
  enqueue(run_id, event, event.time_s, true);
}
void StoreWriter::post_step(std::int64_t run_id, const StepRow& step) { enqueue(run_id, step, step.ended_s, true); }

void StoreWriter::flush(std::int64_t run_id) {
  std::uint64_t seq = 0;
  {
    const std::lock_guard lock(mutex_);
    const Run& r = run_locked(run_id);
    if (r.error) throw_run_error(r);
    seq = r.queued;
  }
  wait_durable(run_id, seq);
}

void StoreWriter::end_run(std::int64_t run_id, RunOutcome outcome, const std::string& reason,
                          std::chrono::system_clock::time_point ended_at, const std::string& cycler_serial,
                          EndKind kind) {
  if (outcome == RunOutcome::kRunning) {
    throw StoreError(path_, "writing the run's end", 0, "the outcome of an ended run cannot be 'running'");
  }
  std::unique_lock lock(mutex_);
  Run& r = run_locked(run_id);
  if (r.end_queued) throw StoreError(path_, fmt::format("ending run {}", run_id), 0, "the run is already being ended");
  r.end_queued = true;
  End end{outcome, kind, reason, ended_at, cycler_serial};
  if (r.error) {
    // Its rows are not all in the file: never recorded as complete.
    if (end.outcome == RunOutcome::kCompleted) end.outcome = RunOutcome::kFailed;
    end.kind = EndKind::kStoreError;
    end.reason += fmt::format("; rows were lost: {}", r.error->what());
  }
  r.queue.push_back(std::move(end));
  const std::uint64_t seq = ++r.queued;
  ++pending_rows_;
  if (!oldest_pending_at_) oldest_pending_at_ = std::chrono::steady_clock::now();
  urgent_ = true;
  work_cv_.notify_one();
  done_cv_.wait(lock, [&] { return r.durable >= seq; });
  const bool ended = r.ended;
  std::optional<StoreError> error = r.error;
  if (ended) runs_.erase(run_id);  // r is gone from here on
  if (!ended) {
    // The end did not reach the file: the run stays open and the next open marks it interrupted.
    throw error ? *error : StoreError(path_, fmt::format("ending run {}", run_id), 0, "the end was not written");
  }
  if (error) throw *error;
}

std::int64_t StoreWriter::create_campaign(const CampaignHeader& campaign) { return control(campaign); }
std::int64_t StoreWriter::begin_run(const RunHeader& header) { return control(header); }

std::int64_t StoreWriter::control(std::variant<CampaignHeader, RunHeader> header) {
  Control c{std::move(header), std::nullopt, std::nullopt, std::nullopt, false};
  std::unique_lock lock(mutex_);
  if (stopping_) throw StoreError(path_, "writing a run header", 0, "the writer is closing");
  controls_.push_back(&c);
  urgent_ = true;
  work_cv_.notify_one();
  done_cv_.wait(lock, [&] { return c.done; });
  if (c.error) throw *c.error;
  return *c.id;
}

WriterStats StoreWriter::stats() const {
  const std::lock_guard lock(mutex_);
  return stats_;
}

void StoreWriter::loop() {
  std::unique_lock lock(mutex_);
  for (;;) {
    while (!stopping_ && !urgent_ && controls_.empty()) {
      if (!oldest_pending_at_) {
        work_cv_.wait(lock);
      } else if (work_cv_.wait_until(lock, *oldest_pending_at_ + options_.max_batch_wait) ==
                 std::cv_status::timeout) {
        break;
      }
    }
    urgent_ = false;
    if (pending_rows_ == 0 && controls_.empty()) {
      if (stopping_) return;
      continue;
    }
    Batch batch;
    batch.controls = std::move(controls_);
    controls_.clear();
    for (auto& [id, run] : runs_) {
      Run& r = *run;
      if (r.queue.empty()) continue;
      Batch::Unit unit{&r, std::move(r.queue), r.queued, std::nullopt, false};
      r.queue.clear();
      r.oldest_queued_s.reset();
      unit.has_end = std::holds_alternative<End>(unit.ops.back());
      batch.rows += unit.ops.size();
      batch.units.push_back(std::move(unit));
    }
    pending_rows_ = 0;
    oldest_pending_at_.reset();

    lock.unlock();
    const auto started = std::chrono::steady_clock::now();
    write_batch(batch);
    const double took_ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - started).count();
    lock.lock();

    if (batch.store_error) {
      ++stats_.failed_commits;
      // Reported to every open run, so each stops safely (rows of this batch are lost).
      for (auto& [id, run] : runs_) {
        if (!run->error) run->error = batch.store_error;
      }
    } else {
      ++stats_.commits;
      stats_.rows_committed += static_cast<std::int64_t>(batch.rows);
      if (stats_.commit_ms.size() < 1'000'000) stats_.commit_ms.push_back(took_ms);
    }
    for (Batch::Unit& unit : batch.units) {
      Run& r = *unit.run;
      r.durable = unit.seq;
      r.oldest_unsaved_s = r.oldest_queued_s;
      if (unit.error && !r.error) {
        r.error = std::move(unit.error);
        ++stats_.runs_failed;
      }
      if (unit.has_end && !batch.store_error) r.ended = true;
    }
    for (Control* c : batch.controls) {
      if (batch.store_error) {
        c->id.reset();
        c->error = batch.store_error;
      }
      if (c->id && std::holds_alternative<RunHeader>(c->header)) {
        auto run = std::make_unique<Run>();
        run->id = *c->id;
        run->live_analysis = c->live_analysis;
        runs_.emplace(*c->id, std::move(run));
      }
      c->done = true;
    }
    done_cv_.notify_all();
  }
}

void StoreWriter::write_batch(Batch& batch) {
  Database& db = store_->database();
  Statements& st = *statements_;
  RowWriter& w = st.rows;
  try {
    Transaction tx(db, fmt::format("committing {} rows of {} runs", batch.rows, batch.units.size()));
    for (Control* c : batch.controls) {
      st.savepoint.run();
      try {
        if (const auto* h = std::get_if<RunHeader>(&c->header)) {
          c->id = w.write_run(*h);
          c->live_analysis = w.find_live_analysis(*c->id);
        } else {
          c->id = w.write_campaign(std::get<CampaignHeader>(c->header));
        }
        st.release.run();
      } catch (const StoreError& e) {
        if (store_wide(e, db)) throw;
        st.rollback_to.run();
        st.release.run();
        c->id.reset();
        c->error = e;
      }
    }
    for (Batch::Unit& unit : batch.units) {
      Run& r = *unit.run;  // only live_analysis is read here, which only this thread writes
      const std::int64_t run = r.id;
      const std::optional<std::int64_t> live = r.live_analysis;
      st.savepoint.run();
      try {
        for (const Op& op : unit.ops) {
          std::visit(
              [&](const auto& row) {
                using T = std::decay_t<decltype(row)>;
                if constexpr (std::is_same_v<T, SampleRow>) {
                  w.write_sample(run, row);
                } else if constexpr (std::is_same_v<T, EstimateRow>) {
                  w.write_estimate(run, live, row);
                } else if constexpr (std::is_same_v<T, PredictionRow>) {
                  w.write_prediction(run, live, row);
                } else if constexpr (std::is_same_v<T, ParasiticRow>) {
                  w.write_parasitic(run, live, row);
                } else if constexpr (std::is_same_v<T, EventRow>) {
                  // A detection is the live analysis's conclusion; every other event is the run's.
                  w.write_event(run, row.kind == EventKind::kDetection ? live : std::nullopt, row);
                } else if constexpr (std::is_same_v<T, StepRow>) {
                  w.write_step(run, row);
                } else {
                  w.write_end(run, row.outcome, row.reason, row.ended_at, row.cycler_serial, row.kind);
                }
              },
              op);
        }
        st.release.run();
      } catch (const StoreError& e) {
        if (store_wide(e, db)) throw;
        st.rollback_to.run();
        unit.error = e;
        if (unit.has_end) {
          // The run's rows are rolled back, but its end is still written, as failed.
          End end = std::get<End>(unit.ops.back());
          if (end.outcome == RunOutcome::kCompleted) end.outcome = RunOutcome::kFailed;
          end.kind = EndKind::kStoreError;
          end.reason += fmt::format("; rows were lost: {}", e.what());
          try {
            w.write_end(run, end.outcome, end.reason, end.ended_at, end.cycler_serial, end.kind);
          } catch (const StoreError& e2) {
            if (store_wide(e2, db)) throw;
            unit.has_end = false;  // no open run with that id: nothing to end
          }
        }
        st.release.run();
      }
    }
    tx.commit();
  } catch (const StoreError& e) {
    batch.store_error = e;
  }
}

}  // namespace hilstand::store
