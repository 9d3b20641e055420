#include "pg/forwarder.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <utility>

#include "pg/pg_schema.h"
#include "store/results_store.h"  // format_utc

namespace hilstand::pg {
namespace {

// The data tables, forwarded in this order for each run. The columns are
// those of both schemas (version 7), run_id first and left out here: it is
// the server's id of the run.
struct TableSpec {
  const char* name;
  std::vector<const char*> columns;
  int analysis_column = -1;  // index in `columns` of analysis_id, mapped to the server's
};

const std::array<TableSpec, 5>& tables() {
  static const std::array<TableSpec, 5> t = {{
      {"samples",
       {"time_s", "set_current_a", "cycler_current_a", "battery_current_a", "string_voltage_v", "pack1_voltage_v",
        "pack2_voltage_v", "relay_closed", "parasitic_resistance_ohm", "pack3_voltage_v", "pack4_voltage_v",
        "pack5_voltage_v", "pack6_voltage_v", "pack7_voltage_v", "pack8_voltage_v"}},
      {"events", {"time_s", "kind", "detail", "analysis_id"}, 3},
      {"estimates", {"time_s", "pack", "soc", "soc_std", "voltage_est_v", "innovation_v", "nis", "analysis_id"}, 7},
      {"predictions",
       {"time_s", "pack", "soc_eom_min", "soc_eom_median", "soc_eom_max", "eod_time_min_s", "eod_time_median_s",
        "eod_time_max_s", "verdict", "probability_complete", "analysis_id"},
       10},
      {"parasitic_estimates", {"time_s", "i_p_a", "R_p_ohm", "R_p_median_ohm", "analysis_id", "episode"}, 4},
  }};
  return t;
}
constexpr std::size_t kSteps = 5;  // marks[kSteps]: the highest step_index on the server
constexpr std::size_t kMarks = 6;

std::string joined(const std::vector<const char*>& columns) {
  std::string s;
  for (const char* c : columns) {
    if (!s.empty()) s += ", ";
    s += c;
  }
  return s;
}

Param to_param(const store::Value& v) {
  if (std::holds_alternative<std::monostate>(v)) return std::nullopt;
  if (const auto* i = std::get_if<std::int64_t>(&v)) return param(*i);
  if (const auto* d = std::get_if<double>(&v)) return param(*d);
  return std::get<std::string>(v);
}

Param column(const store::Statement& s, int i) { return to_param(s.column_value(i)); }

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
    journal_ = std::make_unique<store::Database>(journal_path_, store::OpenMode::kReadOnly);
    const auto version = journal_->scalar_int("PRAGMA user_version", "reading the journal's schema version");
    if (version < 7) {
      const std::string path = journal_path_;
      journal_.reset();
      throw store::StoreError(path, "forwarding", 0,
                              fmt::format("the journal has schema version {}; runs are forwarded from version 7 "
                                          "(open it once with this hilstand, e.g. `hilstand runs --db FILE`)",
                                          version));
    }
  }
  // Every run of the journal is noted as for this server before the server
  // is tried, so the journal says what is not yet there even when it never
  // could be reached. Written only when a run is new to the note.
  if (journal_->scalar_int("SELECT COUNT(*) FROM runs WHERE id NOT IN (SELECT run_id FROM forwarding)",
                           "reading the journal's forwarding notes") > 0) {
    if (!journal_notes_) {
      journal_notes_ = std::make_unique<store::Database>(journal_path_, store::OpenMode::kReadWrite);
    }
    store::Statement note(*journal_notes_,
                          "INSERT OR IGNORE INTO forwarding (run_id, target, end_forwarded, updated_at_utc) "
                          "SELECT id, ?, 0, ? FROM runs",
                          "noting the journal's runs for the server");
    note.bind(1, display_url_).bind(2, store::format_utc(std::chrono::system_clock::now()));
    note.run();
  }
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
  store::Statement r(*journal_,
                     "SELECT uuid, campaign_id, campaign_position, experiment_name, experiment_path, experiment_text, "
                     "experiment_sha256, hilstand_version, stand_identity, started_at_utc, settings_json, seed, "
                     "stand_host, cycler_serial, channel FROM runs WHERE id = ?",
                     "reading a run from the journal");
  r.bind(1, journal_id);
  if (!r.step()) throw store::StoreError(journal_path_, "forwarding", 0, fmt::format("run {} vanished", journal_id));
  Run run;
  run.journal_id = journal_id;
  run.uuid = r.column_text(0);
  if (run.uuid.empty()) {
    throw store::StoreError(journal_path_, "forwarding", 0, fmt::format("run {} has no UUID", journal_id));
  }

  std::optional<std::int64_t> campaign;
  if (!r.is_null(1)) {
    const std::int64_t jc = r.column_int(1);
    if (auto it = campaigns_.find(jc); it != campaigns_.end()) {
      campaign = it->second;
    } else {
      store::Statement c(*journal_,
                         "SELECT uuid, name, file_path, file_text, file_sha256, created_at_utc, notes FROM campaigns "
                         "WHERE id = ?",
                         "reading a campaign from the journal");
      c.bind(1, jc);
      if (!c.step() || c.is_null(0)) {
        throw store::StoreError(journal_path_, "forwarding", 0, fmt::format("campaign {} is missing or has no UUID", jc));
      }
      std::vector<Param> p;
      for (int i = 0; i < 7; ++i) p.push_back(column(c, i));
      pg_->exec_params("INSERT INTO campaigns (uuid, name, file_path, file_text, file_sha256, created_at_utc, notes) "
                       "VALUES ($1, $2, $3, $4, $5, $6, $7) ON CONFLICT (uuid) DO NOTHING",
                       p, "forwarding a campaign");
      Result id = pg_->exec_params("SELECT id FROM campaigns WHERE uuid = $1", {p[0]}, "finding a campaign");
      campaign = id.int64(0, 0);
      campaigns_[jc] = *campaign;
    }
  }

  Result existing = pg_->exec_params("SELECT id, experiment_sha256, started_at_utc FROM runs WHERE uuid = $1",
                                     {param(run.uuid)}, "finding a run on the server");
  if (existing.rows() == 1) {
    if (existing.text(0, 1) != r.column_text(6) || existing.text(0, 2) != r.column_text(9)) {
      throw store::StoreError(
          journal_path_, "forwarding", 0,
          fmt::format("run {} (UUID {}) is on the server with another experiment or start time: two different runs "
                      "share a UUID; nothing of it was forwarded",
                      journal_id, run.uuid));
    }
    run.server_id = existing.int64(0, 0);
  } else {
    // The run, its inputs and (by the trigger) its live analysis, together.
    PgTransaction tx(*pg_, "forwarding a run");
    std::vector<Param> p;
    p.push_back(campaign ? param(*campaign) : std::nullopt);
    for (int i = 2; i < 15; ++i) p.push_back(column(r, i));
    p.push_back(param(run.uuid));
    Result id = pg_->exec_params(
        "INSERT INTO runs (campaign_id, campaign_position, experiment_name, experiment_path, experiment_text, "
        "experiment_sha256, hilstand_version, stand_identity, started_at_utc, settings_json, seed, stand_host, "
        "cycler_serial, channel, uuid) VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15) "
        "RETURNING id",
        p, "forwarding a run");
    run.server_id = id.int64(0, 0);
    store::Statement in(*journal_,
                        "SELECT ri.role, ri.path, ri.sha256, f.size_bytes, f.content FROM run_inputs ri "
                        "JOIN input_files f ON f.sha256 = ri.sha256 WHERE ri.run_id = ? ORDER BY ri.role, ri.path",
                        "reading a run's inputs from the journal");
    in.bind(1, journal_id);
    while (in.step()) {
      pg_->exec_params("INSERT INTO input_files (sha256, size_bytes, content) VALUES ($1, $2, decode($3, 'hex')) "
                       "ON CONFLICT (sha256) DO NOTHING",
                       {param(in.column_text(2)), param(in.column_int(3)), param(hex(in.column_text(4)).substr(2))},
                       "forwarding an input file");
      pg_->exec_params("INSERT INTO run_inputs (run_id, role, path, sha256) VALUES ($1, $2, $3, $4)",
                       {param(run.server_id), param(in.column_text(0)), param(in.column_text(1)),
                        param(in.column_text(2))},
                       "forwarding a run's input");
    }
    tx.commit();
    ++pass.runs_created;
  }

  // Marks: how far the server has each table of this run.
  for (std::size_t t = 0; t < tables().size(); ++t) {
    run.marks[t] = pg_->exec_params(fmt::format("SELECT COALESCE(MAX(source_rowid), 0) FROM {} WHERE run_id = $1",
                                                tables()[t].name),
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

void Forwarder::record(const Run& run) {
  if (!journal_notes_) journal_notes_ = std::make_unique<store::Database>(journal_path_, store::OpenMode::kReadWrite);
  store::Statement s(*journal_notes_,
                     "INSERT INTO forwarding (run_id, target, end_forwarded, updated_at_utc) VALUES (?, ?, ?, ?) "
                     "ON CONFLICT (run_id) DO UPDATE SET target = excluded.target, end_forwarded = excluded.end_forwarded, "
                     "updated_at_utc = excluded.updated_at_utc",
                     "noting in the journal how far a run was forwarded");
  s.bind(1, run.journal_id)
      .bind(2, display_url_)
      .bind(3, std::int64_t{run.end_forwarded ? 1 : 0})
      .bind(4, store::format_utc(std::chrono::system_clock::now()));
  s.run();
}

void Forwarder::map_analyses(Run& run) {
  store::Statement a(*journal_,
                     "SELECT id, name, kind, created_at_utc, settings_json, hilstand_version, notes FROM analyses "
                     "WHERE run_id = ? ORDER BY id",
                     "reading a run's analyses from the journal");
  a.bind(1, run.journal_id);
  while (a.step()) {
    const std::int64_t jid = a.column_int(0);
    if (run.analyses.count(jid)) continue;
    const std::string kind = a.column_text(2);
    std::vector<Param> p = {param(run.server_id), column(a, 1), column(a, 3), column(a, 4), column(a, 5),
                            column(a, 6)};
    if (kind == "live") {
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
                    fmt::format("run {} has no analysis '{}' on the server", run.uuid, a.column_text(1)));
    }
    run.analyses[jid] = id.int64(0, 0);
  }
}

std::int64_t Forwarder::forward_table(Run& run, std::size_t t, std::int64_t budget, std::vector<std::int64_t>& marks) {
  const TableSpec& spec = tables()[t];
  store::Statement s(*journal_,
                     fmt::format("SELECT rowid, {} FROM {} WHERE run_id = ? AND rowid > ? ORDER BY rowid LIMIT ?",
                                 joined(spec.columns), spec.name),
                     "reading rows from the journal");
  s.bind(1, run.journal_id).bind(2, marks[t]).bind(3, budget);
  std::string data;
  std::int64_t n = 0;
  std::int64_t last = marks[t];
  const int columns = static_cast<int>(spec.columns.size());
  while (s.step()) {
    last = s.column_int(0);
    append_copy_field(data, param(run.server_id));
    for (int c = 0; c < columns; ++c) {
      data += '\t';
      if (c == spec.analysis_column && !s.is_null(c + 1)) {
        const auto it = run.analyses.find(s.column_int(c + 1));
        if (it == run.analyses.end()) {
          throw store::StoreError(journal_path_, "forwarding", 0,
                                  fmt::format("a row of {} (rowid {}) names analysis {}, which run {} does not have",
                                              spec.name, last, s.column_int(c + 1), run.journal_id));
        }
        append_copy_field(data, param(it->second));
      } else {
        append_copy_field(data, column(s, c + 1));
      }
    }
    data += '\t';
    append_copy_field(data, param(last));
    data += '\n';
    ++n;
  }
  if (n > 0) {
    pg_->copy_in(fmt::format("COPY {} (run_id, {}, source_rowid) FROM STDIN", spec.name, joined(spec.columns)), data,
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
    journal_->exec("BEGIN", "reading the journal");
    struct EndRead {
      store::Database& db;
      ~EndRead() { sqlite3_exec(db.handle(), "COMMIT", nullptr, nullptr, nullptr); }
    } end_read{*journal_};

    struct JournalRun {
      std::int64_t id;
      std::string outcome, reason;
      store::Value ended_at;
      std::string cycler_serial;  // known once the stand was prepared, written with the run's end
    };
    std::vector<JournalRun> pending;
    {
      store::Statement s(*journal_, "SELECT id, outcome, reason, ended_at_utc, cycler_serial FROM runs ORDER BY id",
                         "listing the journal's runs");
      while (s.step()) {
        const std::int64_t id = s.column_int(0);
        if (auto it = runs_.find(id); it != runs_.end() && it->second.end_forwarded) continue;
        pending.push_back({id, s.column_text(1), s.column_text(2), s.column_value(3), s.column_text(4)});
      }
    }
    // Round robin: a pass that stopped at its transaction limit is followed
    // by one that starts where it stopped, so with many busy runs none waits
    // behind the others.
    std::rotate(pending.begin(),
                std::find_if(pending.begin(), pending.end(), [&](const JournalRun& r) { return r.id >= resume_at_; }),
                pending.end());
    std::vector<Run*> runs;
    for (const JournalRun& jr : pending) {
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
        const JournalRun& jr = pending[next];
        std::vector<std::int64_t> marks = run.marks;
        for (std::size_t t = 0; t < tables().size() && budget > 0; ++t) budget -= forward_table(run, t, budget, marks);
        const bool drained = budget > 0;
        bool ends = false;
        if (drained) {
          store::Statement st(*journal_,
                              "SELECT step_index, name, kind, started_s, ended_s, end_reason, charge_c FROM steps "
                              "WHERE run_id = ? AND step_index > ? ORDER BY step_index",
                              "reading steps from the journal");
          st.bind(1, run.journal_id).bind(2, marks[kSteps]);
          while (st.step()) {
            std::vector<Param> p = {param(run.server_id)};
            for (int i = 0; i < 7; ++i) p.push_back(column(st, i));
            pg_->exec_params("INSERT INTO steps (run_id, step_index, name, kind, started_s, ended_s, end_reason, "
                             "charge_c) VALUES ($1, $2, $3, $4, $5, $6, $7, $8)",
                             p, "forwarding a step");
            marks[kSteps] = st.column_int(0);
          }
          ends = jr.outcome != "running";
          if (ends) {
            pg_->exec_params("UPDATE runs SET outcome = $2, reason = $3, ended_at_utc = $4, cycler_serial = $5 "
                             "WHERE id = $1",
                             {param(run.server_id), param(jr.outcome), param(jr.reason), to_param(jr.ended_at),
                              param(jr.cycler_serial)},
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
    journal_notes_.reset();
    reset_server();
    throw;
  }
  return pass;
}

std::vector<RunForwardState> Forwarder::state() {
  if (!journal_) journal_ = std::make_unique<store::Database>(journal_path_, store::OpenMode::kReadOnly);
  std::vector<RunForwardState> out;
  store::Statement s(*journal_, "SELECT id, uuid, outcome FROM runs ORDER BY id", "listing the journal's runs");
  while (s.step()) {
    RunForwardState r;
    r.journal_run_id = s.column_int(0);
    r.uuid = s.column_text(1);
    r.outcome = s.column_text(2);
    const auto it = runs_.find(r.journal_run_id);
    r.end_forwarded = it != runs_.end() && it->second.end_forwarded;
    for (std::size_t t = 0; t < tables().size(); ++t) {
      store::Statement c(*journal_, fmt::format("SELECT COUNT(*) FROM {} WHERE run_id = ? AND rowid > ?", tables()[t].name),
                         "counting rows not yet forwarded");
      c.bind(1, r.journal_run_id).bind(2, it != runs_.end() ? it->second.marks[t] : std::int64_t{0});
      if (c.step()) r.rows_behind += c.column_int(0);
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
