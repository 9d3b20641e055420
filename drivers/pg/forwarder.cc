#include "pg/forwarder.h"

#include <fmt/format.h>

#include <utility>

#include "pg/pg_run_target.h"
#include "pg/pg_schema.h"

namespace hilstand::pg {

Forwarder::Forwarder(std::string journal_path, std::string url, ForwardOptions options)
    : journal_path_(std::move(journal_path)),
      url_(std::move(url)),
      display_url_(url_without_password(url_)),
      options_(std::move(options)) {}

Forwarder::~Forwarder() = default;

void Forwarder::open() {
  if (!journal_) {
    auto journal = std::make_unique<store::Journal>(journal_path_);
    if (journal->schema_version() < 7) {
      throw store::StoreError(journal_path_, "forwarding", 0,
                              fmt::format("the journal has schema version {}; runs are forwarded from version 7 "
                                          "(open it once with this hilstand, e.g. `hilstand runs --db FILE`)",
                                          journal->schema_version()));
    }
    journal_ = std::move(journal);
  }
  // Every run of the journal is noted as for this server before the server
  // is tried, so the journal says what is not yet there even when it never
  // could be reached.
  journal_->note_new_runs(display_url_, std::chrono::system_clock::now());
  if (!copier_) {
    pg_ = std::make_unique<Connection>(url_, options_.connect);
    check_and_migrate(*pg_, true);
    target_ = std::make_unique<PgRunTarget>(*pg_, display_url_);
    store::CopyOptions copy{.max_rows_per_transaction = static_cast<std::int64_t>(options_.max_rows_per_transaction),
                            .max_transactions_per_pass = options_.max_transactions_per_pass};
    // The journal's `forwarding` notes say what `hilstand runs` shows of a journal.
    copy.on_run = [this](std::int64_t run, bool end_forwarded) {
      journal_->note_forwarded(run, display_url_, end_forwarded, std::chrono::system_clock::now());
    };
    copier_ = std::make_unique<store::RunCopier>(*journal_, *target_, std::move(copy));
  }
}

void Forwarder::reset() {
  // Whatever was cached may be ahead of what the server committed (a COMMIT
  // whose answer never came): the next pass reads it all again from the server.
  copier_.reset();
  target_.reset();
  pg_.reset();
}

ForwardPass Forwarder::pass() {
  try {
    open();
    return copier_->pass();
  } catch (const PgError&) {
    reset();
    throw;
  } catch (const store::StoreError&) {
    // A journal that failed is opened again next pass; the server's marks are
    // still good, but reading them again costs little and keeps one path.
    reset();
    journal_.reset();
    throw;
  }
}

std::vector<RunForwardState> Forwarder::state() {
  if (!journal_) journal_ = std::make_unique<store::Journal>(journal_path_);
  if (copier_) return copier_->state();
  // No pass has reached the server since the last failure: everything is behind as far as we know.
  std::vector<RunForwardState> out;
  const store::ReadTransaction snapshot = journal_->snapshot();
  for (const store::JournalRun& jr : journal_->runs()) {
    RunForwardState r{.source_run_id = jr.id, .uuid = jr.uuid, .outcome = jr.outcome};
    for (const store::ExportTable t : store::kRowTables) r.rows_behind += journal_->count_rows_after(t, jr.id, 0);
    out.push_back(std::move(r));
  }
  return out;
}

BackgroundForwarder::BackgroundForwarder(std::string journal_path, std::string url, ForwardOptions options,
                                         std::chrono::milliseconds interval, std::chrono::milliseconds max_backoff)
    : forwarder_(std::move(journal_path), std::move(url), std::move(options)),
      interval_(interval),
      max_backoff_(max_backoff),
      thread_([this] { loop(); }) {}

BackgroundForwarder::~BackgroundForwarder() {
  {
    std::lock_guard lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  thread_.join();
}

ForwarderStatus BackgroundForwarder::status() const {
  std::lock_guard lock(mu_);
  return status_;
}

void BackgroundForwarder::poke() {
  {
    std::lock_guard lock(mu_);
    poked_ = true;
  }
  cv_.notify_all();
}

std::vector<RunForwardState> BackgroundForwarder::state() {
  std::lock_guard lock(forwarder_mu_);
  return forwarder_.state();
}

bool BackgroundForwarder::drain(std::chrono::steady_clock::time_point deadline) {
  std::unique_lock lock(mu_);
  // A pass that starts after this call has seen everything committed before it.
  const std::int64_t after = status_.passes + status_.failed_passes + 1;
  poked_ = true;
  cv_.notify_all();
  return done_cv_.wait_until(lock, deadline, [&] {
    return status_.passes + status_.failed_passes > after && status_.caught_up && all_ended_forwarded_;
  });
}

void BackgroundForwarder::loop() {
  std::chrono::milliseconds backoff = interval_;
  std::unique_lock lock(mu_);
  while (!stop_) {
    lock.unlock();
    bool ok = false;
    ForwardPass pass;
    std::string error;
    try {
      std::lock_guard pass_lock(forwarder_mu_);
      pass = forwarder_.pass();
      ok = true;
    } catch (const std::exception& e) {
      error = e.what();
    }
    lock.lock();
    if (ok) {
      ++status_.passes;
      status_.connected = true;
      status_.rows_forwarded += pass.rows;
      status_.caught_up = pass.caught_up;
      status_.last_error.clear();
      status_.last_success = std::chrono::steady_clock::now();
      // Caught up and no journal run still waiting for its end to be forwarded.
      all_ended_forwarded_ = pass.caught_up;
      backoff = interval_;
    } else {
      ++status_.failed_passes;
      status_.connected = false;
      status_.caught_up = false;
      status_.last_error = error;
      backoff = std::min(max_backoff_, backoff * 2);
    }
    done_cv_.notify_all();
    if (ok && !pass.caught_up) continue;  // a backlog: the next pass at once
    cv_.wait_for(lock, ok ? interval_ : backoff, [&] { return stop_ || poked_; });
    poked_ = false;
  }
}

}  // namespace hilstand::pg
