#include "pg/pg_run_target.h"

#include "pg/pg_schema.h"
#include "store/results_reader.h"
#include "store/results_store.h"

#include <fmt/format.h>

#include <utility>

namespace hilstand::pg {
namespace {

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

std::vector<Param> params_of(const store::RowValues& row) {
  std::vector<Param> p;
  for (const store::Value& v : row.values) p.push_back(to_param(v));
  return p;
}

std::string hex(const std::string& bytes) {
  static constexpr char digits[] = "0123456789abcdef";
  std::string out;
  out.reserve(2 * bytes.size());
  for (const unsigned char c : bytes) {
    out += digits[c >> 4];
    out += digits[c & 15];
  }
  return out;
}

}  // namespace

PgRunTarget::PgRunTarget(Connection& connection, std::string display_url)
    : pg_(connection), display_url_(std::move(display_url)) {}

std::unique_ptr<store::RunTarget::Transaction> PgRunTarget::begin(std::string_view operation) {
  struct Tx : Transaction {
    Tx(Connection& c, std::string_view op) : tx(c, op) {}
    void commit() override { tx.commit(); }
    PgTransaction tx;
  };
  return std::make_unique<Tx>(pg_, operation);
}

std::optional<store::RunTarget::FoundRun> PgRunTarget::find_run(const std::string& uuid) {
  Result r = pg_.exec_params("SELECT id, experiment_sha256, started_at_utc, outcome FROM runs WHERE uuid = $1",
                             {param(uuid)}, "finding a run on the server");
  if (r.rows() != 1) return std::nullopt;
  FoundRun found{.id = r.int64(0, 0),
                 .experiment_sha256 = r.text(0, 1),
                 .started_at_utc = r.text(0, 2),
                 .end_copied = r.text(0, 3) != "running"};
  // How far the server has each table of this run.
  for (std::size_t t = 0; t < store::kRowTables.size(); ++t) {
    found.marks[t] = pg_.exec_params(fmt::format("SELECT COALESCE(MAX(source_rowid), 0) FROM {} WHERE run_id = $1",
                                                 store::row_table(store::kRowTables[t]).name),
                                     {param(found.id)}, "reading how far a run was forwarded")
                         .int64(0, 0);
  }
  found.marks[store::kStepMark] =
      pg_.exec_params("SELECT COALESCE(MAX(step_index), -1) FROM steps WHERE run_id = $1", {param(found.id)},
                      "reading how far a run was forwarded")
          .int64(0, 0);
  return found;
}

std::pair<std::int64_t, bool> PgRunTarget::campaign(const store::Record& campaign) {
  const store::RowValues row = store::campaign_row(campaign);
  Result added = pg_.exec_params(fmt::format("INSERT INTO campaigns ({}) VALUES ({}) ON CONFLICT (uuid) DO NOTHING "
                                             "RETURNING id",
                                             fmt::join(row.columns, ", "), placeholders(row.columns.size())),
                                 params_of(row), "forwarding a campaign");
  if (added.rows() == 1) return {added.int64(0, 0), true};
  return {pg_.exec_params("SELECT id FROM campaigns WHERE uuid = $1", {param(campaign.text("uuid"))},
                          "finding a campaign")
              .int64(0, 0),
          false};
}

std::int64_t PgRunTarget::add_run(const store::Record& run, std::optional<std::int64_t> campaign,
                                  const std::vector<store::StoredInput>& inputs) {
  const store::RowValues row = store::run_header(run, campaign);
  Result id = pg_.exec_params(fmt::format("INSERT INTO runs ({}) VALUES ({}) RETURNING id", fmt::join(row.columns, ", "),
                                          placeholders(row.columns.size())),
                              params_of(row), "forwarding a run");
  const std::int64_t server_id = id.int64(0, 0);
  for (const store::StoredInput& in : inputs) {
    pg_.exec_params("INSERT INTO input_files (sha256, size_bytes, content) VALUES ($1, $2, decode($3, 'hex')) "
                    "ON CONFLICT (sha256) DO NOTHING",
                    {param(in.sha256), param(static_cast<std::int64_t>(in.file.content.size())),
                     param(hex(in.file.content))},
                    "forwarding an input file");
    pg_.exec_params("INSERT INTO run_inputs (run_id, role, path, sha256) VALUES ($1, $2, $3, $4)",
                    {param(server_id), param(to_string(in.file.role)), param(in.file.path), param(in.sha256)},
                    "forwarding a run's input");
  }
  return server_id;
}

std::int64_t PgRunTarget::analysis(std::int64_t run, const store::AnalysisRecord& a) {
  const std::vector<Param> p = {param(run),        param(a.name),           param(a.created_at_utc),
                                param(a.settings_json), param(a.hilstand_version), param(a.notes)};
  if (a.kind == AnalysisKind::kLive) {
    // Made by the server's trigger with the run; its settings as the journal has them, byte for byte.
    pg_.exec_params("UPDATE analyses SET created_at_utc = $3, settings_json = $4, hilstand_version = $5, "
                    "notes = $6 WHERE run_id = $1 AND kind = 'live' AND name = $2",
                    p, "forwarding the live analysis");
  } else {
    pg_.exec_params("INSERT INTO analyses (run_id, name, kind, created_at_utc, settings_json, hilstand_version, "
                    "notes) VALUES ($1, $2, 'reprocess', $3, $4, $5, $6) ON CONFLICT (run_id, name) DO NOTHING",
                    p, "forwarding an analysis");
  }
  Result id = pg_.exec_params("SELECT id FROM analyses WHERE run_id = $1 AND name = $2", {p[0], p[1]},
                              "finding an analysis on the server");
  if (id.rows() != 1) {
    throw PgError(display_url_, "forwarding an analysis", "", fmt::format("run {} has no analysis '{}'", run, a.name));
  }
  return id.int64(0, 0);
}

std::unique_ptr<store::RunTarget::RowSink> PgRunTarget::rows(store::ExportTable table, std::int64_t run) {
  // The rows as COPY's text, sent in one COPY by finish().
  struct Sink : RowSink {
    Sink(Connection& pg, const store::RowTable& spec, std::int64_t run) : pg(pg), spec(spec), run(run) {}
    void add(const store::JournalRow& row, std::optional<std::int64_t> analysis) override {
      append_copy_field(data, param(run));
      for (std::size_t c = 0; c < row.values.size(); ++c) {
        data += '\t';
        const bool is_analysis = static_cast<int>(c) == spec.analysis_column && analysis;
        append_copy_field(data, is_analysis ? param(*analysis) : to_param(row.values[c]));
      }
      data += '\t';
      append_copy_field(data, param(row.rowid));
      data += '\n';
    }
    void finish() override {
      if (data.empty()) return;
      pg.copy_in(fmt::format("COPY {} (run_id, {}, source_rowid) FROM STDIN", spec.name, spec.column_list()), data,
                 fmt::format("forwarding {}", spec.name));
      data.clear();
    }
    Connection& pg;
    const store::RowTable& spec;
    std::int64_t run;
    std::string data;
  };
  return std::make_unique<Sink>(pg_, store::row_table(table), run);
}

void PgRunTarget::add_step(std::int64_t run, const StepRow& st) {
  pg_.exec_params("INSERT INTO steps (run_id, step_index, name, kind, started_s, ended_s, end_reason, charge_c) "
                  "VALUES ($1, $2, $3, $4, $5, $6, $7, $8)",
                  {param(run), param(std::int64_t{st.index}), param(st.name), param(to_string(st.kind)),
                   param(st.started_s), param(st.ended_s), param(st.end_reason), param(st.charge_c)},
                  "forwarding a step");
}

void PgRunTarget::end_run(std::int64_t run, const store::JournalRun& end) {
  pg_.exec_params("UPDATE runs SET outcome = $2, reason = $3, ended_at_utc = $4, cycler_serial = $5, end_kind = $6 "
                  "WHERE id = $1",
                  {param(run), param(to_string(end.outcome)), param(end.reason), end.ended_at_utc,
                   param(end.cycler_serial), param(to_string(end.end_kind))},
                  "forwarding a run's end");
}

store::MergeCounts merge_into_server(const std::string& url, const std::string& source_path,
                                     const ConnectOptions& connect) {
  // An older source is brought to this schema first (the copy reads version 7 on).
  store::open_for_reading(source_path);
  store::Journal source(source_path);
  Connection server(url, connect);
  check_and_migrate(server, true);
  PgRunTarget target(server, url_without_password(url));
  // In transactions of the forwarder's size, as many as it takes.
  store::RunCopier copier(source, target,
                          {.max_rows_per_transaction = 50000,
                           .whole_runs = true,
                           .source_writer_alive = store::writer_active(source_path)});
  store::MergeCounts counts;
  for (bool caught_up = false; !caught_up;) {
    const store::CopyPass pass = copier.pass();
    counts.campaigns_added += pass.campaigns_created;
    counts.campaigns_present += pass.campaigns_present;
    counts.runs_added += pass.runs_created;
    counts.runs_present += pass.runs_present;
    counts.rows_added += pass.rows;
    caught_up = pass.caught_up;
  }
  return counts;
}

}  // namespace hilstand::pg
