#include "pg/forwarder.h"

#include <fmt/format.h>

#include <algorithm>
#include <span>
#include <string_view>
#include <utility>

#include "pg/pg_schema.h"

namespace hilstand::pg {
namespace {

// The data tables, forwarded in the order of store::kRowTables for each run,
// with the columns store::row_table gives (run_id, left out there, is the
// server's id of the run here); then the run's steps.
constexpr std::size_t kSteps = store::kRowTables.size();  // marks[kSteps]: the highest step_index on the server
constexpr std::size_t kMarks = kSteps + 1;

Param to_param(const store::Value& v) {
  if (std::holds_alternative<std::monostate>(v)) return std::nullopt;
  if (const auto* i = std::get_if<std::int64_t>(&v)) return param(*i);
  if (const auto* d = std::get_if<double>(&v)) return param(*d);
  return std::get<std::string>(v);
}

// "$1, $2, ..., $n".
std::string placeholders(std::size_t n) {
  std::string s;
  for (std::size_t i = 1; i <= n; ++i) s += fmt::format("{}${}", i > 1 ? ", " : "", i);
  return s;
}

std::string hex(const std::string& bytes) {
  static constexpr char digits[] = "0123456789abcdef";
  std::string out = "\\x";
  out.reserve(2 + 2 * bytes.size());
  for (const unsigned char c : bytes) {
    out += digits[c >> 4];
    out += digits[c & 15];
  }
  return out;
}

}  // namespace

struct Forwarder::Run {
  std::int64_t journal_id = 0;
  std::string uuid;
  std::int64_t server_id = 0;
  std::map<std::int64_t, std::int64_t> analyses;  // journal analysis id -> server's
  std::vector<std::int64_t> marks = std::vector<std::int64_t>(kMarks, 0);
  bool end_forwarded = false;
};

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
  if (!pg_) {
    pg_ = std::make_unique<Connection>(url_, options_.connect);
    check_and_migrate(*pg_, true);
  }
}

void Forwarder::reset_server() {
  // Whatever was cached may be ahead of what the server committed (a COMMIT
  // whose answer never came): read it all again from the server.
  pg_.reset();
  runs_.clear();
  campaigns_.clear();
}

Forwarder::Run& Forwarder::run_for(std::int64_t journal_id, ForwardPass& pass) {
  if (auto it = runs_.find(journal_id); it != runs_.end()) return it->second;
  const std::optional<store::Record> r = journal_->record("runs", journal_id);
  if (!r) throw store::StoreError(journal_path_, "forwarding", 0, fmt::format("run {} vanished", journal_id));
  Run run;
  run.journal_id = journal_id;
  run.uuid = r->text("uuid");
  if (run.uuid.empty()) {
    throw store::StoreError(journal_path_, "forwarding", 0, fmt::format("run {} has no UUID", journal_id));
  }

  std::optional<std::int64_t> campaign;
  if (const auto* jc = std::get_if<std::int64_t>(&r->at("campaign_id"))) {
    if (auto it = campaigns_.find(*jc); it != campaigns_.end()) {
      campaign = it->second;
    } else {
      campaign = forward_campaign(*jc);
      campaigns_[*jc] = *campaign;
    }
  }

  Result existing = pg_->exec_params("SELECT id, experiment_sha256, started_at_utc FROM runs WHERE uuid = $1",
                                     {param(run.uuid)}, "finding a run on the server");
  if (existing.rows() == 1) {
    if (existing.text(0, 1) != r->text("experiment_sha256") || existing.text(0, 2) != r->text("started_at_utc")) {
      throw store::StoreError(
          journal_path_, "forwarding", 0,
          fmt::format("run {} (UUID {}) is on the server with another experiment or start time: two different runs "
                      "share a UUID; nothing of it was forwarded",
                      journal_id, run.uuid));
    }
    run.server_id = existing.int64(0, 0);
  } else {
    // The run, its inputs and (by the trigger) its live analysis, together:
    // every column of its header as the journal has it, the campaign the
    // server's; its end goes with its last rows (forward_end).
    PgTransaction tx(*pg_, "forwarding a run");
    std::vector<std::string_view> columns;
    std::vector<Param> values;
    for (std::size_t i = 0; i < r->table->columns.size(); ++i) {
      const store::Column& c = r->table->columns[i];
      if (c.primary_key || c.set_at_end) continue;
      columns.push_back(c.name);
      values.push_back(c.name == "campaign_id" ? (campaign ? param(*campaign) : std::nullopt) : to_param(r->values[i]));
    }
    Result id = pg_->exec_params(fmt::format("INSERT INTO runs ({}) VALUES ({}) RETURNING id",
                                             fmt::join(columns, ", "), placeholders(columns.size())),
                                 values, "forwarding a run");
    run.server_id = id.int64(0, 0);
    for (const store::StoredInput& in : journal_->inputs(journal_id)) {
      pg_->exec_params("INSERT INTO input_files (sha256, size_bytes, content) VALUES ($1, $2, decode($3, 'hex')) "
                       "ON CONFLICT (sha256) DO NOTHING",
                       {param(in.sha256), param(static_cast<std::int64_t>(in.file.content.size())),
                        param(hex(in.file.content).substr(2))},
                       "forwarding an input file");
      pg_->exec_params("INSERT INTO run_inputs (run_id, role, path, sha256) VALUES ($1, $2, $3, $4)",
                       {param(run.server_id), param(to_string(in.file.role)), param(in.file.path), param(in.sha256)},
                       "forwarding a run's input");
    }
    tx.commit();
    ++pass.runs_created;
  }

  // Marks: how far the server has each table of this run.
  for (std::size_t t = 0; t < store::kRowTables.size(); ++t) {
    run.marks[t] = pg_->exec_params(fmt::format("SELECT COALESCE(MAX(source_rowid), 0) FROM {} WHERE run_id = $1",
                                                store::row_table(store::kRowTables[t]).name),
                                    {param(run.server_id)}, "reading how far a run was forwarded")
                       .int64(0, 0);
  }
  run.marks[kSteps] = pg_->exec_params("SELECT COALESCE(MAX(step_index), -1) FROM steps WHERE run_id = $1",
                                       {param(run.server_id)}, "reading how far a run was forwarded")
                          .int64(0, 0);
  Result ended = pg_->exec_params("SELECT outcome FROM runs WHERE id = $1", {param(run.server_id)}, "reading a run");
  run.end_forwarded = ended.text(0, 0) != "running";
  record(run);
  return runs_.emplace(journal_id, std::move(run)).first->second;
}

std::int64_t Forwarder::forward_campaign(std::int64_t journal_id) {
  const std::optional<store::Record> c = journal_->record("campaigns", journal_id);
  if (!c || c->text("uuid").empty()) {
    throw store::StoreError(journal_path_, "forwarding", 0,
                            fmt::format("campaign {} is missing or has no UUID", journal_id));
  }
  std::vector<std::string_view> columns;
  std::vector<Param> values;
  for (std::size_t i = 0; i < c->table->columns.size(); ++i) {
    if (c->table->columns[i].primary_key) continue;
    columns.push_back(c->table->columns[i].name);
    values.push_back(to_param(c->values[i]));
  }
  pg_->exec_params(fmt::format("INSERT INTO campaigns ({}) VALUES ({}) ON CONFLICT (uuid) DO NOTHING",
                               fmt::join(columns, ", "), placeholders(columns.size())),
                   values, "forwarding a campaign");
  return pg_->exec_params("SELECT id FROM campaigns WHERE uuid = $1", {param(c->text("uuid"))}, "finding a campaign")
      .int64(0, 0);
}

void Forwarder::record(const Run& run) {
  journal_->note_forwarded(run.journal_id, display_url_, run.end_forwarded, std::chrono::system_clock::now());
}

void Forwarder::map_analyses(Run& run) {
  for (const store::AnalysisRecord& a : journal_->analyses(run.journal_id)) {
    if (run.analyses.count(a.id)) continue;
    const std::vector<Param> p = {param(run.server_id),       param(a.name),  param(a.created_at_utc),
                                  param(a.settings_json),     param(a.hilstand_version), param(a.notes)};
    if (a.kind == AnalysisKind::kLive) {
      // Made by the server's trigger with the run; its settings as the journal has them, byte for byte.
      pg_->exec_params("UPDATE analyses SET created_at_utc = $3, settings_json = $4, hilstand_version = $5, "
                       "notes = $6 WHERE run_id = $1 AND kind = 'live' AND name = $2",
                       p, "forwarding the live analysis");
    } else {
      pg_->exec_params("INSERT INTO analyses (run_id, name, kind, created_at_utc, settings_json, hilstand_version, "
                       "notes) VALUES ($1, $2, 'reprocess', $3, $4, $5, $6) ON CONFLICT (run_id, name) DO NOTHING",
                       p, "forwarding an analysis");
    }
    Result id = pg_->exec_params("SELECT id FROM analyses WHERE run_id = $1 AND name = $2", {p[0], p[1]},
                                 "finding an analysis on the server");
    if (id.rows() != 1) {
      throw PgError(display_url_, "forwarding an analysis", "",
                    fmt::format("run {} has no analysis '{}' on the server", run.uuid, a.name));
    }
    run.analyses[a.id] = id.int64(0, 0);
  }
}

std::int64_t Forwarder::forward_table(Run& run, std::size_t t, std::int64_t budget, std::vector<std::int64_t>& marks) {
  const store::ExportTable table = store::kRowTables[t];
  const store::RowTable& spec = store::row_table(table);
  std::string data;
  std::int64_t last = marks[t];
  const std::int64_t n =
      journal_->read_rows_after(table, run.journal_id, marks[t], budget, [&](const store::JournalRow& row) {
        last = row.rowid;
        append_copy_field(data, param(run.server_id));
        for (std::size_t c = 0; c < row.values.size(); ++c) {
          data += '\t';
          if (static_cast<int>(c) == spec.analysis_column && row.analysis_id) {
            const auto it = run.analyses.find(*row.analysis_id);
            if (it == run.analyses.end()) {
              throw store::StoreError(journal_path_, "forwarding", 0,
                                      fmt::format("a row of {} (rowid {}) names analysis {}, which run {} does not have",
                                                  spec.name, last, *row.analysis_id, run.journal_id));
            }
            append_copy_field(data, param(it->second));
          } else {
            append_copy_field(data, to_param(row.values[c]));
          }
        }
        data += '\t';
        append_copy_field(data, param(last));
        data += '\n';
      });
  if (n > 0) {
    pg_->copy_in(fmt::format("COPY {} (run_id, {}, source_rowid) FROM STDIN", spec.name, spec.column_list()), data,
                 fmt::format("forwarding {}", spec.name));
    marks[t] = last;
  }
  return n;
}

ForwardPass Forwarder::pass() {
  ForwardPass pass;
  try {
    open();
    // One snapshot of the journal for the whole pass: a run read as ended
    // here has every one of its rows in the same snapshot (end_run commits
    // them together).
    const store::ReadTransaction snapshot = journal_->snapshot();
    std::vector<store::JournalRun> pending = journal_->runs([&](std::int64_t id) {
      const auto it = runs_.find(id);
      return it == runs_.end() || !it->second.end_forwarded;
    });
    // Round robin: a pass that stopped at its transaction limit is followed
    // by one that starts where it stopped, so with many busy runs none waits
    // behind the others.
    std::rotate(pending.begin(),
                std::find_if(pending.begin(), pending.end(),
                             [&](const store::JournalRun& r) { return r.id >= resume_at_; }),
                pending.end());
    std::vector<Run*> runs;
    for (const store::JournalRun& jr : pending) {
      Run& run = run_for(jr.id, pass);
      map_analyses(run);
      runs.push_back(&run);
    }
    // Transactions of up to the row budget each, many runs in one (a commit
    // is an fsync on the server: one per run would not keep up with hundreds
    // of channels); a run's end in the transaction that takes its last rows.
    std::size_t next = 0;
    int transactions = 0;
    while (next < runs.size()) {
      if (transactions++ >= options_.max_transactions_per_pass) break;
      struct Done {
        Run* run;
        std::vector<std::int64_t> marks;
        bool ends;
      };
      std::vector<Done> done;
      PgTransaction tx(*pg_, "forwarding rows");
      std::int64_t budget = static_cast<std::int64_t>(options_.max_rows_per_transaction);
      while (next < runs.size() && budget > 0) {
        Run& run = *runs[next];
        if (run.end_forwarded) {
          ++next;
          continue;
        }
        const store::JournalRun& jr = pending[next];
        std::vector<std::int64_t> marks = run.marks;
        for (std::size_t t = 0; t < store::kRowTables.size() && budget > 0; ++t) {
          budget -= forward_table(run, t, budget, marks);
        }
        const bool drained = budget > 0;
        bool ends = false;
        if (drained) {
          for (const StepRow& st : journal_->steps_after(run.journal_id, marks[kSteps])) {
            pg_->exec_params("INSERT INTO steps (run_id, step_index, name, kind, started_s, ended_s, end_reason, "
                             "charge_c) VALUES ($1, $2, $3, $4, $5, $6, $7, $8)",
                             {param(run.server_id), param(std::int64_t{st.index}), param(st.name),
                              param(to_string(st.kind)), param(st.started_s), param(st.ended_s),
                              param(st.end_reason), param(st.charge_c)},
                             "forwarding a step");
            marks[kSteps] = st.index;
          }
          ends = jr.outcome != RunOutcome::kRunning;
          if (ends) {
            pg_->exec_params("UPDATE runs SET outcome = $2, reason = $3, ended_at_utc = $4, cycler_serial = $5, "
                             "end_kind = $6 WHERE id = $1",
                             {param(run.server_id), param(to_string(jr.outcome)), param(jr.reason), jr.ended_at_utc,
                              param(jr.cycler_serial), param(to_string(jr.end_kind))},
                             "forwarding a run's end");
          }
          ++next;
        }
        done.push_back({&run, std::move(marks), ends});
      }
      tx.commit();
      // Only now are the marks the server's.
      for (Done& d : done) {
        d.run->marks = std::move(d.marks);
        if (d.ends) {
          d.run->end_forwarded = true;
          ++pass.runs_ended;
          record(*d.run);
        }
      }
      pass.rows += static_cast<std::int64_t>(options_.max_rows_per_transaction) - budget;
    }
    pass.caught_up = next >= runs.size();
    resume_at_ = pass.caught_up ? 0 : pending[next].id;
  } catch (const PgError&) {
    reset_server();
    throw;
  } catch (const store::StoreError&) {
    // A journal that failed is opened again next pass; the server's marks are
    // still good, but reading them again costs little and keeps one path.
    journal_.reset();
    reset_server();
    throw;
  }
  return pass;
}

std::vector<RunForwardState> Forwarder::state() {
  if (!journal_) journal_ = std::make_unique<store::Journal>(journal_path_);
  // The runs and their counts from one snapshot.
  const store::ReadTransaction snapshot = journal_->snapshot();
  std::vector<RunForwardState> out;
  for (const store::JournalRun& jr : journal_->runs()) {
    RunForwardState r;
    r.journal_run_id = jr.id;
    r.uuid = jr.uuid;
    r.outcome = jr.outcome;
    const auto it = runs_.find(r.journal_run_id);
    r.end_forwarded = it != runs_.end() && it->second.end_forwarded;
    for (std::size_t t = 0; t < store::kRowTables.size(); ++t) {
      r.rows_behind += journal_->count_rows_after(store::kRowTables[t], r.journal_run_id,
                                                  it != runs_.end() ? it->second.marks[t] : std::int64_t{0});
    }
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
