#include "store/merge.h"

#include <fmt/format.h>

#include "store/journal.h"
#include "store/results_reader.h"
#include "store/run_copy.h"
#include "store/sqlite.h"

namespace hilstand::store {
namespace {

// "?, ?, ?" for `n` parameters.
std::string placeholders(std::size_t n) {
  std::string s;
  for (std::size_t i = 0; i < n; ++i) s += i ? ", ?" : "?";
  return s;
}

// INSERT INTO `table` of `row`, its values bound.
void insert(Database& db, std::string_view table, const RowValues& row, std::string_view operation) {
  Statement s(db,
              fmt::format("INSERT INTO {} ({}) VALUES ({})", table, fmt::join(row.columns, ", "),
                          placeholders(row.columns.size())),
              operation);
  for (std::size_t i = 0; i < row.values.size(); ++i) s.bind(static_cast<int>(i) + 1, row.values[i]);
  s.run();
}

// A results file as a target of the copy (merge): it keeps no source rowids,
// so it takes each pass in one transaction and a run it has is whole.
class FileTarget final : public RunTarget {
 public:
  explicit FileTarget(Database& db) : db_(db) {}

  std::unique_ptr<RunTarget::Transaction> begin(std::string_view operation) override {
    struct Tx : RunTarget::Transaction {
      Tx(Database& db, std::string_view op) : tx(db, op) {}
      void commit() override { tx.commit(); }
      store::Transaction tx;
    };
    return std::make_unique<Tx>(db_, operation);
  }
  std::string describe() const override { return db_.path(); }
  bool resumes() const override { return false; }

  std::optional<FoundRun> find_run(const std::string& uuid) override {
    Statement s(db_, "SELECT id, experiment_sha256, started_at_utc FROM runs WHERE uuid = ?", "finding a run");
    s.bind(1, uuid);
    if (!s.step()) return std::nullopt;
    return FoundRun{.id = s.column_int(0),
                    .experiment_sha256 = s.column_text(1),
                    .started_at_utc = s.column_text(2),
                    .end_copied = true};
  }

  std::pair<std::int64_t, bool> campaign(const Record& campaign) override {
    Statement s(db_, "SELECT id FROM campaigns WHERE uuid = ?", "finding a campaign");
    s.bind(1, campaign.text("uuid"));
    if (s.step()) return {s.column_int(0), false};
    insert(db_, "campaigns", campaign_row(campaign), "writing a campaign");
    return {db_.last_insert_rowid(), true};
  }

  std::int64_t add_run(const Record& run, std::optional<std::int64_t> campaign,
                       const std::vector<StoredInput>& inputs) override {
    insert(db_, "runs", run_header(run, campaign), "writing a run");
    const std::int64_t id = db_.last_insert_rowid();
    Statement file(db_, "INSERT OR IGNORE INTO input_files (sha256, size_bytes, content) VALUES (?, ?, ?)",
                   "writing an input file");
    Statement input(db_, "INSERT INTO run_inputs (run_id, role, path, sha256) VALUES (?, ?, ?, ?)",
                    "writing a run's input");
    for (const StoredInput& in : inputs) {
      file.bind(1, in.sha256).bind(2, static_cast<std::int64_t>(in.file.content.size())).bind_blob(3, in.file.content);
      file.run();
      file.reset();
      input.bind(1, id).bind(2, to_string(in.file.role)).bind(3, in.file.path).bind(4, in.sha256);
      input.run();
      input.reset();
    }
    return id;
  }

  std::int64_t analysis(std::int64_t run, const AnalysisRecord& a) override {
    if (a.kind == AnalysisKind::kLive) {
      Statement live(db_,
                     "UPDATE analyses SET created_at_utc = ?, settings_json = ?, hilstand_version = ?, notes = ? "
                     "WHERE run_id = ? AND kind = 'live' AND name = ?",
                     "copying the live analysis");
      live.bind(1, a.created_at_utc).bind(2, a.settings_json).bind(3, a.hilstand_version).bind(4, a.notes);
      live.bind(5, run).bind(6, a.name);
      live.run();
    } else {
      Statement add(db_,
                    "INSERT INTO analyses (run_id, name, kind, created_at_utc, settings_json, hilstand_version, "
                    "notes) VALUES (?, ?, 'reprocess', ?, ?, ?, ?) ON CONFLICT (run_id, name) DO NOTHING",
                    "copying an analysis");
      add.bind(1, run).bind(2, a.name).bind(3, a.created_at_utc).bind(4, a.settings_json);
      add.bind(5, a.hilstand_version).bind(6, a.notes);
      add.run();
    }
    Statement id(db_, "SELECT id FROM analyses WHERE run_id = ? AND name = ?", "finding an analysis");
    id.bind(1, run).bind(2, a.name);
    if (!id.step()) {
      throw StoreError(db_.path(), "copying an analysis", 0, fmt::format("run {} has no analysis '{}'", run, a.name));
    }
    return id.column_int(0);
  }

  std::unique_ptr<RowSink> rows(ExportTable table, std::int64_t run) override {
    struct Sink : RowSink {
      Sink(Database& db, const RowTable& spec, std::int64_t run)
          : spec(spec),
            insert(db,
                   fmt::format("INSERT INTO {} (run_id, {}) VALUES ({})", spec.name, spec.column_list(),
                               placeholders(spec.columns.size() + 1)),
                   fmt::format("writing {}", spec.name)),
            run(run) {}
      void add(const JournalRow& row, std::optional<std::int64_t> analysis) override {
        insert.bind(1, run);
        for (std::size_t c = 0; c < row.values.size(); ++c) {
          const int at = static_cast<int>(c) + 2;
          if (static_cast<int>(c) == spec.analysis_column && analysis) {
            insert.bind(at, *analysis);
          } else {
            insert.bind(at, row.values[c]);
          }
        }
        insert.run();
        insert.reset();
      }
      void finish() override {}
      const RowTable& spec;
      Statement insert;
      std::int64_t run;
    };
    return std::make_unique<Sink>(db_, row_table(table), run);
  }

  void add_step(std::int64_t run, const StepRow& st) override {
    Statement s(db_,
                "INSERT INTO steps (run_id, step_index, name, kind, started_s, ended_s, end_reason, charge_c) "
                "VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                "writing a step");
    s.bind(1, run).bind(2, st.index).bind(3, st.name).bind(4, to_string(st.kind)).bind(5, st.started_s);
    s.bind(6, st.ended_s).bind(7, st.end_reason).bind(8, st.charge_c);
    s.run();
  }

  void end_run(std::int64_t run, const JournalRun& end) override {
    Statement s(db_,
                "UPDATE runs SET outcome = ?, reason = ?, ended_at_utc = ?, cycler_serial = ?, end_kind = ? "
                "WHERE id = ?",
                "writing a run's end");
    s.bind(1, to_string(end.outcome)).bind(2, end.reason);
    if (end.ended_at_utc) {
      s.bind(3, *end.ended_at_utc);
    } else {
      s.bind_null(3);
    }
    s.bind(4, end.cycler_serial).bind(5, to_string(end.end_kind)).bind(6, run);
    s.run();
  }

 private:
  Database& db_;
};

}  // namespace

MergeCounts merge_into(ResultsStore& out, const std::string& source_path) {
  out.flush();
  // An older source is brought to this schema first (the copy reads version 7 on).
  open_for_reading(source_path);
  Journal source(source_path);
  FileTarget target(out.database());
  RunCopier copier(source, target, {.whole_runs = true, .source_writer_alive = writer_active(source_path)});
  const CopyPass pass = copier.pass();
  return MergeCounts{.campaigns_added = pass.campaigns_created,
                     .campaigns_present = pass.campaigns_present,
                     .runs_added = pass.runs_created,
                     .runs_present = pass.runs_present,
                     .rows_added = pass.rows};
}

}  // namespace hilstand::store
