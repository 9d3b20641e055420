#include "pg/pg_analysis_writer.h"

#include <fmt/format.h>

#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "common/verdict.h"
#include "store/results_store.h"  // format_utc

namespace hilstand::pg {
namespace {

using Param = std::optional<std::string>;

Param num(double v) {
  if (std::isnan(v)) return std::nullopt;  // kNoValue is NULL, as on SQLite
  if (std::isinf(v)) return std::string(v > 0 ? "Infinity" : "-Infinity");
  return fmt::format("{}", v);
}
Param num(std::optional<int> v) { return v ? Param(std::to_string(*v)) : std::nullopt; }

// Rows of one table as INSERTs of up to kRowsPerInsert rows each (PostgreSQL
// takes at most 65 535 parameters per statement).
class MultiInsert {
 public:
  MultiInsert(Connection& db, std::string head, int columns, std::string operation)
      : db_(db), head_(std::move(head)), columns_(columns), operation_(std::move(operation)) {}

  void add(std::vector<Param> row) {
    for (auto& p : row) params_.push_back(std::move(p));
    if (++rows_ == kRowsPerInsert) flush();
  }
  void flush() {
    if (rows_ == 0) return;
    std::string sql = head_ + " VALUES ";
    int n = 0;
    for (int r = 0; r < rows_; ++r) {
      sql += r ? ",(" : "(";
      for (int c = 0; c < columns_; ++c) sql += fmt::format("{}${}", c ? "," : "", ++n);
      sql += ')';
    }
    db_.exec_params(sql, params_, operation_);
    params_.clear();
    rows_ = 0;
  }

 private:
  static constexpr int kRowsPerInsert = 1000;
  Connection& db_;
  std::string head_;
  int columns_;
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

  MultiInsert estimates(db,
                        "INSERT INTO estimates (run_id, time_s, pack, soc, soc_std, voltage_est_v, innovation_v, nis, "
                        "analysis_id)",
                        9, operation);
  for (const auto& r : rows.estimates) {
    estimates.add({run, num(r.time_s), std::to_string(r.pack), num(r.soc), num(r.soc_std), num(r.voltage_est_v),
                   num(r.innovation_v), num(r.nis), id});
  }
  estimates.flush();
  MultiInsert predictions(db,
                          "INSERT INTO predictions (run_id, time_s, pack, soc_eom_min, soc_eom_median, soc_eom_max, "
                          "eod_time_min_s, eod_time_median_s, eod_time_max_s, verdict, probability_complete, "
                          "analysis_id)",
                          12, operation);
  for (const auto& r : rows.predictions) {
    predictions.add({run, num(r.time_s), num(r.pack), num(r.soc_eom_min), num(r.soc_eom_median), num(r.soc_eom_max),
                     num(r.eod_time_min_s), num(r.eod_time_median_s), num(r.eod_time_max_s),
                     std::string(to_string(r.verdict)), num(r.probability_complete), id});
  }
  predictions.flush();
  MultiInsert parasitic(db,
                        "INSERT INTO parasitic_estimates (run_id, time_s, i_p_a, R_p_ohm, R_p_median_ohm, "
                        "analysis_id, episode)",
                        7, operation);
  for (const auto& r : rows.parasitic) {
    parasitic.add({run, num(r.time_s), num(r.i_p_a), num(r.R_p_ohm), num(r.R_p_median_ohm), id,
                   r.episode > 0 ? num(std::optional<int>(r.episode)) : std::nullopt});
  }
  parasitic.flush();
  MultiInsert events(db, "INSERT INTO events (run_id, time_s, kind, detail, analysis_id)", 5, operation);
  for (const auto& e : rows.events) {
    events.add({run, num(e.time_s), std::string(to_string(e.kind)), e.detail, id});
  }
  events.flush();
  db.exec("COMMIT", operation);
  rollback.committed = true;
  return std::stoll(id);
}

}  // namespace hilstand::pg
