#include "pg/pg_analysis_writer.h"

#include <fmt/format.h>

#include <cmath>
#include <optional>
#include <span>
#include <string>
#include <vector>

#include "common/verdict.h"
#include "store/results_store.h"  // format_utc
#include "store/row_fields.h"

namespace hilstand::pg {
namespace {

// One row's parameters, bound by position as an SQLite statement's are, so
// the rows go through the same field tables (store/row_fields.h). A parameter
// not bound is NULL.
class ParamRow {
 public:
  explicit ParamRow(std::size_t columns) : params_(columns) {}
  void bind(int i, double v) { params_[at(i)] = param(v); }
  void bind(int i, std::int64_t v) { params_[at(i)] = param(v); }
  void bind(int i, std::string_view v) { params_[at(i)] = param(v); }
  void bind(int i, const std::string& v) { params_[at(i)] = param(std::string_view(v)); }
  void bind(int i, const std::optional<std::int64_t>& v) { params_[at(i)] = param(v); }
  std::vector<Param>& params() { return params_; }

 private:
  static std::size_t at(int i) { return static_cast<std::size_t>(i - 1); }
  std::vector<Param> params_;
};

// Rows of one table as INSERTs of up to kRowsPerInsert rows each (PostgreSQL
// takes at most 65 535 parameters per statement).
template <typename Row>
class MultiInsert {
 public:
  MultiInsert(Connection& db, std::string_view table, std::span<const store::Field<ParamRow, Row>> fields,
              std::string operation)
      : db_(db),
        fields_(store::in_table_order(table, fields)),
        head_(fmt::format("INSERT INTO {} ({})", table, store::column_list(fields_))),
        operation_(std::move(operation)) {}

  void add(const store::RowKeys& keys, const Row& row) {
    ParamRow p(fields_.size());
    for (std::size_t i = 0; i < fields_.size(); ++i) fields_[i]->bind(p, static_cast<int>(i) + 1, keys, row);
    for (auto& v : p.params()) params_.push_back(std::move(v));
    if (++rows_ == kRowsPerInsert) flush();
  }
  void flush() {
    if (rows_ == 0) return;
    std::string sql = head_ + " VALUES ";
    int n = 0;
    for (int r = 0; r < rows_; ++r) {
      sql += r ? ",(" : "(";
      for (std::size_t c = 0; c < fields_.size(); ++c) sql += fmt::format("{}${}", c ? "," : "", ++n);
      sql += ')';
    }
    db_.exec_params(sql, params_, operation_);
    params_.clear();
    rows_ = 0;
  }

 private:
  static constexpr int kRowsPerInsert = 1000;
  Connection& db_;
  std::vector<const store::Field<ParamRow, Row>*> fields_;
  std::string head_;
  std::string operation_;
  std::vector<Param> params_;
  int rows_ = 0;
};

}  // namespace

std::int64_t write_analysis(Connection& db, const AnalysisHeader& h, const AnalysisRows& rows) {
  const std::string operation = fmt::format("writing analysis '{}' of run {}", h.name, h.run_id);
  const std::string run = std::to_string(h.run_id);
  db.exec("BEGIN", operation);
  struct Rollback {
    Connection& db;
    bool committed = false;
    ~Rollback() {
      if (committed) return;
      try {
        db.exec("ROLLBACK", "rolling back");
      } catch (const store::StoreError&) {  // the connection is gone; so is the transaction
      }
    }
  } rollback{db};
  {
    // FOR SHARE: the run cannot be deleted or its end undone while the analysis is written.
    const Result r = db.exec_params("SELECT ended_at_utc IS NOT NULL FROM runs WHERE id = $1 FOR SHARE", {run},
                                    operation);
    if (r.rows() == 0) throw store::StoreError(db.url_for_messages(), operation, 0, fmt::format("there is no run {}", h.run_id));
    if (r.text(0, 0) != "t") {
      throw store::StoreError(db.url_for_messages(), operation, 0,
                              fmt::format("run {} has not ended (still running or interrupted before its end); "
                                          "analyse it once it has ended",
                                          h.run_id));
    }
  }
  {
    const Result r =
        db.exec_params("SELECT id FROM analyses WHERE run_id = $1 AND name = $2", {run, h.name}, operation);
    if (r.rows() > 0) {
      throw store::StoreError(db.url_for_messages(), operation, 0,
                              fmt::format("run {} already has an analysis named '{}' (id {}); choose another --name",
                                          h.run_id, h.name, r.text(0, 0)));
    }
  }
  const Result inserted = db.exec_params(
      "INSERT INTO analyses (run_id, name, kind, created_at_utc, settings_json, hilstand_version, notes) "
      "VALUES ($1, $2, 'reprocess', $3, $4, $5, $6) RETURNING id",
      {run, h.name, store::format_utc(h.created_at), h.settings_json, h.hilstand_version, h.notes}, operation);
  const std::string id = std::string(inserted.text(0, 0));

  const store::RowKeys keys{h.run_id, std::stoll(id)};
  MultiInsert<EstimateRow> estimates(db, "estimates", store::estimate_fields<ParamRow>(), operation);
  for (const auto& r : rows.estimates) estimates.add(keys, r);
  estimates.flush();
  MultiInsert<PredictionRow> predictions(db, "predictions", store::prediction_fields<ParamRow>(), operation);
  for (const auto& r : rows.predictions) predictions.add(keys, r);
  predictions.flush();
  MultiInsert<ParasiticRow> parasitic(db, "parasitic_estimates", store::parasitic_fields<ParamRow>(), operation);
  for (const auto& r : rows.parasitic) parasitic.add(keys, r);
  parasitic.flush();
  MultiInsert<EventRow> events(db, "events", store::event_fields<ParamRow>(), operation);
  for (const auto& e : rows.events) events.add(keys, e);
  events.flush();
  db.exec("COMMIT", operation);
  rollback.committed = true;
  return std::stoll(id);
}

}  // namespace hilstand::pg
