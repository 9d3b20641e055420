// hilstand report: one self-contained HTML file of runs or a campaign, and
// hilstand metrics: the prognostic metrics of the same selection as text or JSON.

#include <fmt/format.h>

#include <cmath>
#include <fstream>
#include <iostream>
#include <memory>

#include "commands.h"
#include "common/error.h"
#include "common/version.h"
#include "report/html_report.h"
#include "report/report_data.h"
#include "db_args.h"
#include "run_args.h"

namespace hilstand::cli {
namespace {

struct SelectionArgs {
  std::string db_path;  // results_db(): --db, else HILSTAND_DB, else results.db
  RunList runs;
  std::optional<std::int64_t> campaign_id;
  std::string analysis;
  report::MetricsOptions metrics;
};

void add_selection(CLI::App* cmd, SelectionArgs& a) {
  cmd->add_option("--db", a.db_path, kDbHelp);
  add_runs_argument(cmd, a.runs);
  cmd->add_option("--campaign", a.campaign_id, "Every run of this campaign, in its order");
  cmd->add_option("--analysis", a.analysis,
                  "Which analysis of each run: an id, or a name every run has (default: the live one; "
                  "`hilstand show RUN` lists them)");
  cmd->add_option("--alpha", a.metrics.alpha, "alpha of the alpha-lambda accuracy (default 0.2)")
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--lambda", a.metrics.lambda, "lambda: where t_lambda falls between the first prediction and EOD "
                                                "(default 0.5)")
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--ph-alpha", a.metrics.ph_alpha,
                  "Prognostic-horizon bounds as a fraction of the true EOD time (default 0.2)")
      ->check(CLI::Range(0.0, 1.0));
}

report::RunSelection selection(const SelectionArgs& a);

// The selected runs, from an SQLite file (which must exist) or PostgreSQL.
report::ReportData load(const SelectionArgs& a, const report::ReportOptions& options) {
  const std::string db = results_db(a.db_path);
  if (!pg::is_postgres_url(db)) return report::load_report_data(db, selection(a), options);
  const std::unique_ptr<store::ResultsReader> reader = open_results_reader(db);
  return report::load_report_data(*reader, selection(a), options);
}

report::RunSelection selection(const SelectionArgs& a) {
  const std::vector<std::int64_t> runs = a.runs.all();
  if (runs.empty() == !a.campaign_id) {
    throw InputError("name the runs to report (RUN... or --run RUN) or one campaign (--campaign ID), not both and not "
                     "neither");
  }
  return {runs, a.campaign_id, a.analysis};
}

struct ReportArgs {
  SelectionArgs sel;
  std::string out_path;
  std::string flight_plan;
  std::string title;
};

int run_report(const ReportArgs& a) {
  report::ReportOptions options;
  options.metrics = a.sel.metrics;
  options.flight_plan_path = a.flight_plan;
  const report::ReportData data = load(a.sel, options);
  const std::string tmp = a.out_path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw InputError(a.out_path, 0, "cannot open the report file for writing; choose another -o");
    report::write_html_report(data, {a.title, fmt::format("hilstand {}", kVersion)}, out);
    out.close();
    if (!out) throw InputError(a.out_path, 0, "could not write the whole report (disk full?)");
  }
  if (std::rename(tmp.c_str(), a.out_path.c_str()) != 0) {
    throw InputError(a.out_path, 0, "could not move the finished report into place");
  }
  for (const auto& w : data.warnings) fmt::print(stderr, "hilstand report: {}\n", w);
  fmt::print(stderr, "hilstand report: {} run(s) written to {}\n", data.runs.size(), a.out_path);
  return kExitOk;
}

std::string opt(const std::optional<double>& v, int digits = 1) {
  return v ? fmt::format("{:.{}f}", *v, digits) : "-";
}
std::string num(double v, int digits = 1) { return std::isfinite(v) ? fmt::format("{:.{}f}", v, digits) : "-"; }

struct MetricsArgs {
  SelectionArgs sel;
  std::string format = "table";
};

int run_metrics(const MetricsArgs& a) {
  report::ReportOptions options;
  options.metrics = a.sel.metrics;
  const report::ReportData data = load(a.sel, options);
  if (a.format == "json") {
    std::cout << report::metrics_json(data).dump(2) << "\n";
    return kExitOk;
  }
  const auto& o = data.metrics_options;
  fmt::print("alpha = {}, lambda = {} (alpha-lambda accuracy); prognostic horizon bounds +-{} x true EOD\n", o.alpha,
             o.lambda, o.ph_alpha);
  fmt::print("{:>4}  {:<24} {:<10} {:>5} {:>6} {:>6} {:>6} {:>9} {:>9} {:>10} {:>9} {:>6} {:>8}  {}\n", "run", "name",
             "mission", "pred", "right", "wrong", "undec", "1st unsafe", "true EOD", "mean|err|", "t_lambda",
             "a-l ok", "PH (s)", "analysis");
  for (const auto& r : data.runs) {
    const auto& m = r.metrics;
    std::string tl = "-", ok = "-", ph = "-", mae = "-", eod = "-";
    if (m.eod) {
      eod = num(m.eod->true_eod_s);
      mae = num(m.eod->mean_abs_error_s);
      tl = opt(m.eod->t_lambda_s);
      ok = m.eod->alpha_lambda_ok ? (*m.eod->alpha_lambda_ok ? "yes" : "no") : "n/a";
      ph = m.eod->prognostic_horizon_s ? num(*m.eod->prognostic_horizon_s) : "none";
    }
    fmt::print("{:>4}  {:<24} {:<10} {:>5} {:>6} {:>6} {:>6} {:>9} {:>9} {:>10} {:>9} {:>6} {:>8}  {}\n", r.info.id,
               r.info.name.substr(0, 24), to_string(m.result), r.predictions.time_s.size(), m.verdicts.right,
               m.verdicts.wrong, m.verdicts.undecided, opt(m.first_unsafe_s), eod, mae, tl, ok, ph,
               fmt::format("{} {}", r.info.analysis_id, r.info.analysis_name));
  }
  for (const auto& r : data.runs) {
    if (!r.metrics.eod || r.metrics.eod->points.empty()) continue;
    fmt::print("\nrun {} {}: EOD prediction error (predicted median - true {:.1f} s)\n", r.info.id, r.info.name,
               r.metrics.eod->true_eod_s);
    fmt::print("{:>9} {:>12} {:>9} {:>10} {:>10} {:>8} {:>6} {:>6}\n", "t_p (s)", "pred EOD (s)", "error (s)",
               "RUL* (s)", "RUL (s)", "rel err", "cone", "PH");
    for (const auto& p : r.metrics.eod->points) {
      fmt::print("{:>9.1f} {:>12} {:>9} {:>10.1f} {:>10} {:>8} {:>6} {:>6}\n", p.time_s, num(p.eod_median_s),
                 num(p.error_s), p.true_rul_s, num(p.predicted_rul_s), num(p.relative_error, 3),
                 p.in_alpha_cone ? "in" : "out", p.in_ph_bounds ? "in" : "out");
    }
  }
  const auto& c = data.calibration;
  fmt::print("\nverdicts over runs with a known result: {} right, {} wrong, {} undecided\n", data.verdicts.right,
             data.verdicts.wrong, data.verdicts.undecided);
  fmt::print("completion probability over {} predictions: Brier score {}\n", c.count, num(c.brier_score, 4));
  fmt::print("{:>11} {:>6} {:>10} {:>9}\n", "bin", "count", "mean p", "observed");
  for (const auto& b : c.bins) {
    fmt::print("{:>4.1f}-{:<6.1f} {:>6} {:>10} {:>9}\n", b.lower, b.upper, b.count, num(b.mean_probability, 3),
               num(b.observed_fraction, 3));
  }
  return kExitOk;
}

}  // namespace

void add_report(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<ReportArgs>();
  CLI::App* cmd = app.add_subcommand("report", "Write one self-contained HTML report of runs or a campaign");
  add_selection(cmd, args->sel);
  cmd->add_option("-o,--out", args->out_path, "The HTML file to write")->required();
  cmd->add_option("--flight-plan", args->flight_plan,
                  "Flight plan for the predicted power (default: each run's own, from its settings)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--title", args->title, "Title of the report");
  cmd->callback([args, &exit_code] { exit_code = run_report(*args); });

  auto margs = std::make_shared<MetricsArgs>();
  CLI::App* mcmd = app.add_subcommand("metrics", "Prognostic metrics of runs whose outcome is known");
  add_selection(mcmd, margs->sel);
  mcmd->add_option("--format", margs->format, "table or json")->check(CLI::IsMember({"table", "json"}));
  mcmd->callback([margs, &exit_code] { exit_code = run_metrics(*margs); });
}

}  // namespace hilstand::cli
