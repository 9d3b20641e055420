#pragma once
// The lab store on PostgreSQL as a target of the run copy (store/run_copy.h):
// what the forwarder and `hilstand merge -o postgresql://...` write through.
// Each data row carries its source rowid (`source_rowid`, unique per run), so
// how far a run's table came is that column's maximum, read back from the
// server: a transaction that failed, or whose COMMIT was never acknowledged,
// is sent again from where the server says it stopped. Rows go by COPY.

#include <memory>
#include <string>

#include "pg/pg_connection.h"
#include "store/merge.h"
#include "store/run_copy.h"

namespace hilstand::pg {

class PgRunTarget final : public store::RunTarget {
 public:
  // Writes on `connection`, which outlives the target and has the schema
  // (check_and_migrate); `display_url` names it in messages.
  PgRunTarget(Connection& connection, std::string display_url);

  std::unique_ptr<Transaction> begin(std::string_view operation) override;
  std::string describe() const override { return display_url_; }
  bool resumes() const override { return true; }
  std::optional<FoundRun> find_run(const std::string& uuid) override;
  std::pair<std::int64_t, bool> campaign(const store::Record& campaign) override;
  std::int64_t add_run(const store::Record& run, std::optional<std::int64_t> campaign,
                       const std::vector<store::StoredInput>& inputs) override;
  std::int64_t analysis(std::int64_t run, const store::AnalysisRecord& a) override;
  std::unique_ptr<RowSink> rows(store::ExportTable table, std::int64_t run) override;
  void add_step(std::int64_t run, const StepRow& step) override;
  void end_run(std::int64_t run, const store::JournalRun& end) override;

 private:
  Connection& pg_;
  std::string display_url_;
};

// hilstand merge into the lab store: every campaign and run of the results
// file at `source_path` copied to the server at `url` through the forwarder's
// copy, each run taken whole (one still running is refused while its writer
// lives, and arrives interrupted when its writer died). A run the server has
// in part, as a forwarder left it, is completed from where it stopped; one it
// has whole is skipped. The schema is created or migrated first.
store::MergeCounts merge_into_server(const std::string& url, const std::string& source_path,
                                     const ConnectOptions& connect = {});

}  // namespace hilstand::pg
