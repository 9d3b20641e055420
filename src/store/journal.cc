#include "store/journal.h"

#include <fmt/format.h>

#include <stdexcept>
#include <utility>

#include "store/results_store.h"  // format_utc
#include "store/row_columns.h"
#include "store/sqlite_connection.h"

namespace hilstand::store {
namespace {

using namespace row_columns;

// The columns of both schemas (version 7) but run_id, as the tables have them.
constexpr std::string_view kSampleColumns[] = {
    "time_s", "set_current_a", "cycler_current_a", "battery_current_a", "string_voltage_v", "pack1_voltage_v",
    "pack2_voltage_v", "relay_closed", "parasitic_resistance_ohm", "pack3_voltage_v", "pack4_voltage_v",
    "pack5_voltage_v", "pack6_voltage_v", "pack7_voltage_v", "pack8_voltage_v"};
constexpr std::string_view kEventColumns[] = {"time_s", "kind", "detail", "analysis_id"};
constexpr std::string_view kEstimateColumns[] = {
    "time_s", "pack", "soc", "soc_std", "voltage_est_v", "innovation_v", "nis", "analysis_id"};
constexpr std::string_view kPredictionColumns[] = {
    "time_s", "pack", "soc_eom_min", "soc_eom_median", "soc_eom_max", "eod_time_min_s", "eod_time_median_s",
    "eod_time_max_s", "verdict", "probability_complete", "analysis_id"};
constexpr std::string_view kParasiticColumns[] = {
    "time_s", "i_p_a", "R_p_ohm", "R_p_median_ohm", "analysis_id", "episode"};

// In the order of kRowTables.
constexpr RowTable kTables[] = {
    {"samples", kSampleColumns},
    {"events", kEventColumns, 3},
    {"estimates", kEstimateColumns, 7},
    {"predictions", kPredictionColumns, 10},
    {"parasitic_estimates", kParasiticColumns, 4},
};
static_assert(std::size(kTables) == kRowTables.size());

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

std::string RowTable::column_list() const {
  std::string s;
  for (const std::string_view c : columns) {
    if (!s.empty()) s += ", ";
    s += c;
  }
  return s;
}

const RowTable& row_table(ExportTable table) { return kTables[slot(table)]; }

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
  Statement s(*db_, "SELECT id, outcome, reason, ended_at_utc, cycler_serial, uuid FROM runs ORDER BY id",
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
    out.push_back(std::move(r));
  }
  return out;
}

std::optional<RunRecord> Journal::run(std::int64_t run_id) { return reader_->find_run(run_id); }

std::optional<CampaignRecord> Journal::campaign(std::int64_t campaign_id) {
  return reader_->find_campaign(campaign_id);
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
    out.push_back({s.column_int(0), col_text(s, 1), col_text(s, 2), col_text(s, 3), col_text(s, 4), col_text(s, 5),
                   col_text(s, 6)});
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
    r.kind = col_text(s, 2);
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
  const RowTable& spec = kTables[t];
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
        *db_, fmt::format("SELECT COUNT(*) FROM {} WHERE run_id = ? AND rowid > ?", kTables[t].name),
        "counting rows not yet forwarded");
  }
  Reuse s(*count_after_[t]);
  s->bind(1, run_id).bind(2, after_rowid);
  return s->step() ? s->column_int(0) : 0;
}

}  // namespace hilstand::store
