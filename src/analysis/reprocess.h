#pragma once
// hilstand reprocess: the online prognoser run again over a stored run's
// samples with other settings, its output stored as a new analysis of that
// run (store::ResultsStore::write_analysis), never overwriting another.
//
// The prognoser is fed exactly what the live analysis was fed during the run
// (prognoser_analysis.h, from the same factory, inline): every sample's time_s,
// battery_current_a, cycler_current_a as the motor current and the pack
// voltages. So with the run's own settings a re-analysis of a virtual-time run
// reproduces the live rows exactly (a real-time run may differ where the live
// worker skipped a prediction).

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include "analysis/run_settings.h"
#include "records/records.h"

namespace hilstand::store {
class ResultsReader;
}

namespace hilstand::analysis {

struct ReprocessRequest {
  std::string db_path;
  std::int64_t run_id = 0;
  std::string prognoser_file;  // empty: the run's own settings unchanged
  std::string name;            // empty: the prognoser file's stem (or "reprocess")
  std::string notes;
  std::chrono::system_clock::time_point created_at;  // injected: core code reads no clock
  // The database the run is read from and the analysis written to; both empty:
  // the SQLite file db_path (store::ResultsReader, store::ResultsStore). The
  // command line gives PostgreSQL's here (drivers/pg).
  std::function<std::unique_ptr<store::ResultsReader>()> open_reader;
  std::function<std::int64_t(const AnalysisHeader&, const AnalysisRows&)> write_analysis;
};

struct ReprocessResult {
  std::int64_t analysis_id = 0;
  std::string name;
  RunSettings settings;
  std::size_t samples = 0;
  AnalysisRows rows;
  std::optional<double> detection_time_s;
  std::optional<double> first_unsafe_time_s;
};

// The analysis of stored samples with `settings`, not written anywhere.
// Its files from `files` (make_analysis.h, inputs_from_files).
AnalysisRows analyse_samples(const std::vector<SampleRow>& samples, const RunSettings& settings,
                                    const RunFiles& files);

// Reads the run (it must have ended and have samples), analyses it and writes
// the analysis. Throws InputError for a bad run, name or prognoser file, and
// store::StoreError when the database cannot be read or written (e.g. a run
// is being recorded into it: one writer at a time).
ReprocessResult reprocess_run(const ReprocessRequest& request);

}  // namespace hilstand::analysis
