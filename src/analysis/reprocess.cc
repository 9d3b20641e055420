#include "analysis/reprocess.h"

#include <fmt/format.h>

#include <filesystem>

#include "analysis/make_analysis.h"
#include "common/error.h"
#include "common/version.h"
#include "store/results_reader.h"
#include "store/results_store.h"

namespace hilstand::analysis {
namespace {

namespace fs = std::filesystem;

struct StoredRun {
  std::string settings_json;
  bool ended = false;
  std::vector<SampleRow> samples;
  std::vector<InputFile> inputs;  // as stored with the run (none before schema version 7)
};

StoredRun read_run(const ReprocessRequest& request) {
  const std::unique_ptr<store::ResultsReader> opened =
      request.open_reader ? request.open_reader() : std::make_unique<store::ResultsReader>(request.db_path);
  store::ResultsReader& reader = *opened;
  const std::int64_t run_id = request.run_id;
  const store::RunsRow record = reader.run(run_id);
  std::vector<InputFile> inputs;
  for (store::StoredInput& in : reader.run_inputs(run_id)) inputs.push_back(std::move(in.file));
  return {record.settings_json, record.ended_at_utc.has_value(), reader.samples(run_id), std::move(inputs)};
}

void append(AnalysisRows& rows, const AnalysisOutput& out) {
  rows.estimates.insert(rows.estimates.end(), out.estimates.begin(), out.estimates.end());
  if (out.parasitic) rows.parasitic.push_back(*out.parasitic);
  rows.predictions.insert(rows.predictions.end(), out.predictions.begin(), out.predictions.end());
  rows.events.insert(rows.events.end(), out.events.begin(), out.events.end());
}

}  // namespace

AnalysisRows analyse_samples(const std::vector<SampleRow>& samples, const RunSettings& settings,
                                    const RunFiles& files) {
  // The live analysis's own code, inline: the same rows for the same settings.
  const auto analysis = make_analysis(settings, inputs_from_files(settings, files), Timing::kInline);
  AnalysisRows rows;
  rows.estimates.reserve(samples.size() * settings.packs.size());
  for (const auto& s : samples) append(rows, analysis->on_sample(s));
  append(rows, analysis->finish());
  return rows;
}

ReprocessResult reprocess_run(const ReprocessRequest& request) {
  const std::string where = fmt::format("{} run {}", request.db_path, request.run_id);
  const StoredRun run = read_run(request);
  if (!run.ended) {
    throw InputError(where, 0, "the run has not ended (still running, or interrupted and not yet marked); "
                               "re-analyse it once it has ended");
  }
  if (run.samples.empty()) throw InputError(where, 0, "the run has no samples: there is nothing to analyse");

  ReprocessResult result;
  const records::RunRecord record = records::read_run_record(run.settings_json, where);
  records::require_analysis_keys(record, where);
  result.settings = run_settings(record);
  if (!request.prognoser_file.empty()) apply_prognoser_file(request.prognoser_file, result.settings);
  result.name = request.name;
  if (result.name.empty()) {
    result.name = request.prognoser_file.empty() ? std::string("reprocess")
                                                 : fs::path(request.prognoser_file).stem().string();
  }
  if (result.name == "live") {
    throw InputError(where, 0, "'live' names the analysis made during the run; choose another --name");
  }
  // An SQLite file's directory; a PostgreSQL database has none (the current directory).
  const std::string db_dir = request.open_reader ? std::string() : fs::path(request.db_path).parent_path().string();
  result.samples = run.samples.size();
  result.rows = analyse_samples(run.samples, result.settings, RunFiles(run.inputs, db_dir));
  for (const auto& e : result.rows.events) {
    if (e.kind == EventKind::kDetection && !result.detection_time_s) result.detection_time_s = e.time_s;
  }
  for (const auto& p : result.rows.predictions) {
    if (p.verdict == Verdict::kUnsafe && !result.first_unsafe_time_s) result.first_unsafe_time_s = p.time_s;
  }

  AnalysisHeader header;
  header.run_id = request.run_id;
  header.name = result.name;
  records::RunRecord analysed = with_settings(record, result.settings);
  analysed.prognoser_file = request.prognoser_file;
  header.settings_json = records::to_json(analysed);
  header.hilstand_version = kVersion;
  header.created_at = request.created_at;
  header.notes = request.notes;
  if (request.write_analysis) {
    result.analysis_id = request.write_analysis(header, result.rows);
  } else {
    store::ResultsStore store(request.db_path);
    result.analysis_id = store.write_analysis(header, result.rows);
  }
  return result;
}

}  // namespace hilstand::analysis
