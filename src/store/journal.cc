#include "store/journal.h"

#include <fmt/format.h>

#include <stdexcept>
#include <utility>

#include "store/results_store.h"  // format_utc
#include "store/row_columns.h"
#include "store/sqlite_connection.h"
#include "store/tables.h"

namespace hilstand::store {
namespace {

using namespace row_columns;

// One RowTable per kRowTables entry, from the table's description: every
// column but run_id, and where analysis_id is among them.
std::vector<RowTable> make_row_tables() {
  constexpr std::string_view kRunId[] = {"run_id"};
  // The tables' names, in the order of kRowTables.
  constexpr std::string_view kNames[] = {"samples", "events", "estimates", "predictions", "parasitic_estimates"};
  static_assert(std::size(kNames) == kRowTables.size());
  std::vector<RowTable> out;
  for (const std::string_view name : kNames) {
    RowTable r;
    r.name = name;
    r.columns = table(r.name).names(kRunId);
    for (std::size_t i = 0; i < r.columns.size(); ++i) {
      if (r.columns[i] == "analysis_id") r.analysis_column = static_cast<int>(i);
    }
    out.push_back(std::move(r));
  }
  return out;
}

// The index of `table` in kRowTables.
std::size_t slot(ExportTable table) {
  for (std::size_t i = 0; i < kRowTables.size(); ++i) {
    if (kRowTables[i] == table) return i;
  }
  throw std::invalid_argument("a run's steps are not a row table of the journal (Journal::steps_after reads them)");
}

// A prepared statement of the journal's, ready for new bindings, and reset
// again when done with (so it holds no read of the file between uses), also
// when a caller's callback throws.
class Reuse {
 public:
  explicit Reuse(Statement& s) : s_(s) { s_.reset(); }
  ~Reuse() { s_.reset(); }
  Reuse(const Reuse&) = delete;
  Reuse& operator=(const Reuse&) = delete;
  Statement* operator->() { return &s_; }
  Statement& operator*() { return s_; }

 private:
  Statement& s_;
};

}  // namespace

const Value& Record::at(std::string_view column) const {
  const int i = table->index_of(column);
  if (i < 0) throw std::invalid_argument(fmt::format("table {} has no column {}", table->name, column));
  return values.at(static_cast<std::size_t>(i));
}

std::string Record::text(std::string_view column) const {
  const Value& v = at(column);
  if (const auto* s = std::get_if<std::string>(&v)) return *s;
  if (const auto* i = std::get_if<std::int64_t>(&v)) return std::to_string(*i);
  if (const auto* d = std::get_if<double>(&v)) return fmt::format("{}", *d);
  return {};
}

std::string RowTable::column_list() const {
  std::string s;
  for (const std::string_view c : columns) {
    if (!s.empty()) s += ", ";
    s += c;
  }
  return s;
}

const RowTable& row_table(ExportTable t) {
  static const std::vector<RowTable> tables = make_row_tables();
  return tables[slot(t)];
}

Journal::Journal(std::string path) : Journal(std::make_unique<Database>(std::move(path), OpenMode::kReadOnly)) {}

Journal::Journal(std::unique_ptr<Database> db)
    : db_(db.get()),
      // Before the reader's authorizer, which lets no pragma through.
      schema_version_(db->scalar_int("PRAGMA user_version", "reading the journal's schema version")),
      reader_(std::make_unique<ResultsReader>(std::make_unique<SqliteConnection>(std::move(db)))) {}

Journal::~Journal() = default;

const std::string& Journal::path() const { return db_->path(); }

ReadTransaction Journal::snapshot() { return ReadTransaction(*db_, "reading the journal"); }

Database& Journal::notes() {
  if (!notes_) notes_ = std::make_unique<Database>(db_->path(), OpenMode::kReadWrite);
  return *notes_;
}

std::int64_t Journal::note_new_runs(std::string_view target, std::chrono::system_clock::time_point now) {
  if (db_->scalar_int("SELECT COUNT(*) FROM runs WHERE id NOT IN (SELECT run_id FROM forwarding)",
                      "reading the journal's forwarding notes") == 0) {
    return 0;
  }
  Statement note(notes(),
                 "INSERT OR IGNORE INTO forwarding (run_id, target, end_forwarded, updated_at_utc) "
                 "SELECT id, ?, 0, ? FROM runs",
                 "noting the journal's runs for the server");
  note.bind(1, target).bind(2, format_utc(now));
  note.run();
  return notes().changes();
}

void Journal::note_forwarded(std::int64_t run_id, std::string_view target, bool end_forwarded,
                             std::chrono::system_clock::time_point now) {
  Statement s(notes(),
              "INSERT INTO forwarding (run_id, target, end_forwarded, updated_at_utc) VALUES (?, ?, ?, ?) "
              "ON CONFLICT (run_id) DO UPDATE SET target = excluded.target, end_forwarded = excluded.end_forwarded, "
              "updated_at_utc = excluded.updated_at_utc",
              "noting in the journal how far a run was forwarded");
  s.bind(1, run_id).bind(2, target).bind(3, std::int64_t{end_forwarded ? 1 : 0}).bind(4, format_utc(now));
  s.run();
}

std::map<std::int64_t, ResultsReader::Forwarded> Journal::forwarding() { return reader_->forwarding(); }

std::vector<JournalRun> Journal::runs(const std::function<bool(std::int64_t run_id)>& wanted) {
  Statement s(*db_, "SELECT id, outcome, reason, ended_at_utc, cycler_serial, uuid, end_kind FROM runs ORDER BY id",
              "listing the journal's runs");
  std::vector<JournalRun> out;
  while (s.step()) {
    const std::int64_t id = s.column_int(0);
    if (wanted && !wanted(id)) continue;
    JournalRun r;
    r.id = id;
    r.outcome = parse_column(s, 1, &parse_outcome, path(), "runs", "outcome", id, kOutcomes);
    r.reason = col_text(s, 2);
    if (!s.is_null(3)) r.ended_at_utc = s.column_text(3);
    r.cycler_serial = col_text(s, 4);
    r.uuid = col_text(s, 5);
    r.end_kind = parse_column(s, 6, &parse_end_kind, path(), "runs", "end_kind", id, kEndKinds);
    out.push_back(std::move(r));
  }
  return out;
}

std::optional<RunsRow> Journal::run(std::int64_t run_id) { return reader_->find_run(run_id); }

std::optional<CampaignRecord> Journal::campaign(std::int64_t campaign_id) {
  return reader_->find_campaign(campaign_id);
}

std::optional<Record> Journal::record(std::string_view name, std::int64_t id) {
  const Table& t = table(name);
  Statement s(*db_, fmt::format("SELECT {} FROM {} WHERE id = ?", t.column_list(), t.name),
              fmt::format("reading a row of {} from the journal", t.name));
  s.bind(1, id);
  if (!s.step()) return std::nullopt;
  Record r{&t, {}};
  for (int c = 0; c < static_cast<int>(t.columns.size()); ++c) r.values.push_back(s.column_value(c));
  return r;
}

std::vector<StoredInput> Journal::inputs(std::int64_t run_id) { return reader_->run_inputs(run_id); }

std::vector<AnalysisRecord> Journal::analyses(std::int64_t run_id) {
  Statement s(*db_,
              "SELECT id, name, kind, created_at_utc, settings_json, hilstand_version, notes FROM analyses "
              "WHERE run_id = ? ORDER BY id",
              "reading a run's analyses from the journal");
  s.bind(1, run_id);
  std::vector<AnalysisRecord> out;
  while (s.step()) {
    const std::int64_t id = s.column_int(0);
    out.push_back({id, col_text(s, 1),
                   parse_column(s, 2, &parse_analysis_kind, path(), "analyses", "kind", id, kAnalysisKinds),
                   col_text(s, 3), col_text(s, 4), col_text(s, 5), col_text(s, 6)});
  }
  return out;
}

std::vector<StepRow> Journal::steps_after(std::int64_t run_id, std::int64_t after_index) {
  Statement s(*db_,
              "SELECT step_index, name, kind, started_s, ended_s, end_reason, charge_c FROM steps "
              "WHERE run_id = ? AND step_index > ? ORDER BY step_index",
              "reading steps from the journal");
  s.bind(1, run_id).bind(2, after_index);
  std::vector<StepRow> out;
  while (s.step()) {
    StepRow r;
    r.index = static_cast<int>(s.column_int(0));
    r.name = col_text(s, 1);
    r.kind = parse_column(s, 2, &parse_step_kind, path(), "steps", "kind", run_id, kStepKinds);
    r.started_s = col(s, 3);
    r.ended_s = col(s, 4);
    r.end_reason = col_text(s, 5);
    r.charge_c = col(s, 6);  // kNoValue where none was recorded
    out.push_back(std::move(r));
  }
  return out;
}

std::int64_t Journal::read_rows_after(ExportTable table, std::int64_t run_id, std::int64_t after_rowid,
                                      std::int64_t limit, const std::function<void(const JournalRow&)>& each) {
  const std::size_t t = slot(table);
  const RowTable& spec = row_table(kRowTables[t]);
  if (!rows_after_[t]) {
    rows_after_[t] = std::make_unique<Statement>(
        *db_,
        fmt::format("SELECT rowid, {} FROM {} WHERE run_id = ? AND rowid > ? ORDER BY rowid LIMIT ?",
                    spec.column_list(), spec.name),
        "reading rows from the journal");
  }
  Reuse s(*rows_after_[t]);
  s->bind(1, run_id).bind(2, after_rowid).bind(3, limit);
  JournalRow row;
  row.values.resize(spec.columns.size());
  const int columns = static_cast<int>(spec.columns.size());
  std::int64_t n = 0;
  while (s->step()) {
    row.rowid = s->column_int(0);
    for (int c = 0; c < columns; ++c) row.values[static_cast<std::size_t>(c)] = s->column_value(c + 1);
    row.analysis_id = spec.analysis_column >= 0 ? col_int(*s, spec.analysis_column + 1) : std::nullopt;
    each(row);
    ++n;
  }
  return n;
}

std::int64_t Journal::count_rows_after(ExportTable table, std::int64_t run_id, std::int64_t after_rowid) {
  const std::size_t t = slot(table);
  if (!count_after_[t]) {
    count_after_[t] = std::make_unique<Statement>(
        *db_, fmt::format("SELECT COUNT(*) FROM {} WHERE run_id = ? AND rowid > ?", row_table(kRowTables[t]).name),
        "counting rows not yet forwarded");
  }
  Reuse s(*count_after_[t]);
  s->bind(1, run_id).bind(2, after_rowid);
  return s->step() ? s->column_int(0) : 0;
}

}  // namespace hilstand::store
