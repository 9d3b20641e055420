#pragma once
// The store's prepared statements for writing a run's rows, shared by the
// single-run ResultsStore and the many-run StoreWriter so that every INSERT is
// written once. Each write_* runs one statement in whatever transaction the
// caller holds; nothing here buffers or commits. Internal to hilstand_store.

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>

#include "records/records.h"
#include "store/row_fields.h"
#include "store/sqlite.h"

namespace hilstand::store {

// The INSERT of one row table, its columns in the described order (row_fields.h).
template <typename Row>
class RowInsert {
 public:
  RowInsert(Database& db, std::string_view table, std::span<const Field<Statement, Row>> fields,
            std::string_view operation)
      : fields_(in_table_order(table, fields)),
        statement_(db,
                   "INSERT INTO " + std::string(table) + " (" + column_list(fields_) + ") VALUES (" +
                       placeholders(fields_.size()) + ")",
                   operation) {}
  void write(const RowKeys& keys, const Row& row) {
    for (std::size_t i = 0; i < fields_.size(); ++i) fields_[i]->bind(statement_, static_cast<int>(i) + 1, keys, row);
    statement_.run();
  }

 private:
  static std::string placeholders(std::size_t n) {
    std::string out;
    for (std::size_t i = 0; i < n; ++i) out += i == 0 ? "?" : ", ?";
    return out;
  }
  std::vector<const Field<Statement, Row>*> fields_;
  Statement statement_;
};

class RowWriter {
 public:
  explicit RowWriter(Database& db);

  void write_sample(std::int64_t run, const SampleRow& r);
  void write_estimate(std::int64_t run, std::optional<std::int64_t> analysis, const EstimateRow& r);
  void write_prediction(std::int64_t run, std::optional<std::int64_t> analysis, const PredictionRow& r);
  void write_parasitic(std::int64_t run, std::optional<std::int64_t> analysis, const ParasiticRow& r);
  void write_event(std::int64_t run, std::optional<std::int64_t> analysis, const EventRow& e);
  void write_step(std::int64_t run, const StepRow& r);
  std::int64_t write_campaign(const CampaignHeader& c);  // the new campaign's id
  // The new run's id (outcome "running"), with its inputs (run_inputs, and
  // input_files where the content is new). Several statements: the caller
  // holds the transaction.
  std::int64_t write_run(const RunHeader& h);
  // One input of a run: the bytes once in input_files (INSERT OR IGNORE by SHA-256), the row in run_inputs.
  void write_run_input(std::int64_t run, std::string_view role, const std::string& path, std::string_view content);
  // The run's end; throws StoreError when no open run has that id.
  // A non-empty `cycler_serial` (the cycler's own identification, known once
  // the stand was prepared) is recorded with it.
  void write_end(std::int64_t run, RunOutcome outcome, const std::string& reason,
                 std::chrono::system_clock::time_point ended_at, const std::string& cycler_serial, EndKind kind);
  // The id of the run's live analysis (created with the run by the schema); nullopt when there is no such run.
  std::optional<std::int64_t> find_live_analysis(std::int64_t run);

  RowInsert<SampleRow> insert_sample;
  RowInsert<EstimateRow> insert_estimate;
  RowInsert<PredictionRow> insert_prediction;
  RowInsert<ParasiticRow> insert_parasitic;
  RowInsert<EventRow> insert_event;
  RowInsert<StepRow> insert_step;
  Statement insert_campaign, insert_run, end_run, insert_analysis, find_live;
  Statement insert_input_file, insert_run_input;

 private:
  Database& db_;
};

}  // namespace hilstand::store
