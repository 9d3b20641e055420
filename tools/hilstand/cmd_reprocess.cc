// hilstand reprocess: the online prognoser run again over a stored run's
// samples with other settings, stored as a new analysis of the run.

#include <fmt/format.h>

#include <chrono>
#include <memory>

#include "commands.h"
#include "analysis/reprocess.h"
#include "db_args.h"
#include "pg/pg_analysis_writer.h"
#include "run_args.h"

namespace hilstand::cli {
namespace {

std::string seconds(const std::optional<double>& v) { return v ? fmt::format("{:.1f} s", *v) : std::string("never"); }

int run_reprocess(analysis::ReprocessRequest request) {
  request.db_path = results_db(request.db_path);
  std::unique_ptr<pg::Connection> pg_writer;
  if (pg::is_postgres_url(request.db_path)) {
    const std::string url = request.db_path;
    request.open_reader = [url] { return open_results_reader(url); };
    request.write_analysis = [url, &pg_writer](const AnalysisHeader& h, const AnalysisRows& rows) {
      pg_writer = std::make_unique<pg::Connection>(url);
      return pg::write_analysis(*pg_writer, h, rows);
    };
    request.db_path = pg::url_without_password(url);
  }
  const analysis::ReprocessResult r = analysis::reprocess_run(request);
  const auto& s = r.settings;
  fmt::print("run {}: analysis {} '{}' written to {}\n", request.run_id, r.analysis_id, r.name, request.db_path);
  fmt::print("  settings      load bounds +-{:.0f} %, predictions every {} s, detection {} A x {} samples, "
             "{} completion samples\n",
             100 * s.load_bound_fraction, s.prediction_interval_s, s.detection_threshold_a,
             s.detection_debounce_samples, s.completion_samples);
  fmt::print("  rows          {} samples in; {} estimates, {} predictions, {} parasitic estimates out\n", r.samples,
             r.rows.estimates.size(), r.rows.predictions.size(), r.rows.parasitic.size());
  fmt::print("  detection     {}\n  first unsafe  {}\n", seconds(r.detection_time_s), seconds(r.first_unsafe_time_s));
  fmt::print("compare: hilstand show {} --db {}; report it with --analysis {}\n", request.run_id, request.db_path,
             r.name);
  return kExitOk;
}

}  // namespace

void add_reprocess(CLI::App& app, int& exit_code) {
  auto request = std::make_shared<analysis::ReprocessRequest>();
  request->db_path = "";  // results_db(): --db, else HILSTAND_DB, else results.db
  CLI::App* cmd = app.add_subcommand(
      "reprocess", "Run the prognoser again over a stored run's samples with other settings; store a new analysis");
  add_run_argument(cmd, request->run_id);
  cmd->add_option("--prognoser", request->prognoser_file,
                  "Prognoser settings to change (TOML; see src/analysis/README.md); the rest are the run's own")
      ->check(CLI::ExistingFile);
  cmd->add_option("--db", request->db_path, kDbHelp);
  cmd->add_option("--name", request->name, "Name of the new analysis (default: the prognoser file's stem)");
  cmd->add_option("--notes", request->notes, "Free text stored with the analysis");
  cmd->callback([request, &exit_code] {
    request->created_at = std::chrono::system_clock::now();
    exit_code = run_reprocess(*request);
  });
}

}  // namespace hilstand::cli
