// hilstand fit: the model's parameters identified from stored runs or recorded
// files (src/fit), written as an ordinary battery file with its provenance.

#include <fmt/chrono.h>
#include <fmt/format.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <optional>

#include "analysis/run_settings.h"
#include "commands.h"
#include "common/error.h"
#include "common/version.h"
#include "data_args.h"
#include "data_check.h"
#include "fit/fit.h"
#include "fit/held_out.h"
#include "fit/identify.h"
#include "model/battery_file.h"
#include "model/validity.h"
#include "report/fit_report.h"
#include "store/results_reader.h"
#include "store/sha256.h"

namespace hilstand::cli {
namespace {

struct FitArgs {
  std::vector<std::int64_t> runs;  // fitted together (e.g. the two characterization runs)
  std::string db = "results.db";
  int pack = 1;
  std::vector<std::string> data;
  std::vector<std::string> validate;  // held-out files the fitted model is run on
  bool free_unidentifiable = false;
  DataArgs data_args;
  std::string battery;
  std::string free = "q_max,R_s";
  std::optional<double> initial_soc;
  std::string out;
  std::string report;
  bool force = false;
  bool quiet = false;
  int max_iterations = 200;
};

std::string file_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, 0, "cannot open for reading");
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

fit::DataSet from_file(const std::string& path, const FitArgs& a, const BatteryFile& start) {
  data::Recording d = read_data(path, a.data_args);
  check_data(d, start, datacheck::Use::kVoltage, a.data_args, "the start parameters");
  fit::DataSet s;
  s.name = std::filesystem::path(path).stem().string();
  s.source = path;
  s.sha256 = store::sha256_hex(file_bytes(path));
  s.time_s = d.time_s;
  s.current_a = data::current_or_from_power(d);
  if (!d.voltage_v.empty()) {
    s.voltage_v = d.voltage_v;
  } else if (d.pack_voltage_v.size() == 1) {
    s.voltage_v = d.pack_voltage_v[0];
  } else {
    throw InputError(path, 0,
                     d.pack_voltage_v.empty()
                         ? std::string("no voltage column; name one with --columns voltage=NAME")
                         : fmt::format("{} pack voltages and no terminal voltage: fit one pack with --columns "
                                       "voltage=NAME",
                                       d.pack_voltage_v.size()));
  }
  s.initial_soc = a.initial_soc;  // unknown in a file: a parameter of the fit unless given
  return s;
}

fit::DataSet from_run(const FitArgs& a, std::int64_t id) {
  store::ResultsReader reader(a.db);
  const store::RunsRow run = reader.run(id);  // InputError naming the database when there is none
  const std::string where = fmt::format("run {} in {}", id, a.db);
  const analysis::RunSettings settings = analysis::settings_from_run(run.settings_json, where);
  const int packs = static_cast<int>(settings.packs.size());
  if (a.pack < 1 || a.pack > packs) {
    throw InputError(a.db, 0, fmt::format("--pack {}: {} has {} pack{} (1..{})", a.pack, where, packs,
                                          packs == 1 ? "" : "s", packs));
  }
  fit::DataSet s;
  s.name = fmt::format("run {} pack {}", id, a.pack);
  // The run's UUID names it wherever the database goes; the id is only this database's.
  s.source = run.uuid.empty() ? fmt::format("run {} pack {} in {}", id, a.pack, a.db)
                              : fmt::format("run {} pack {} in {} (id {} there)", run.uuid, a.pack, a.db, id);
  std::size_t skipped = 0;
  reader.for_each_sample(id, [&](const SampleRow& row) {
    const double v = row.pack_voltage_v[static_cast<std::size_t>(a.pack - 1)];
    if (!std::isfinite(row.battery_current_a) || !std::isfinite(v)) {
      ++skipped;
      return;
    }
    s.time_s.push_back(row.time_s);
    s.current_a.push_back(row.battery_current_a);
    s.voltage_v.push_back(v);
  });
  if (s.time_s.size() < 2) {
    throw InputError(a.db, 0, fmt::format("{} has {} samples with pack {}'s voltage and the battery current; a fit "
                                          "needs at least 2",
                                          where, s.time_s.size(), a.pack));
  }
  if (skipped > 0 && !a.quiet) {
    fmt::print(stderr, "{}: {} samples without pack {}'s voltage or the battery current left out\n", where, skipped,
               a.pack);
  }
  s.sha256 = store::sha256_hex(fit::series_text(s));
  s.initial_soc = a.initial_soc ? a.initial_soc : std::optional<double>(settings.initial_soc);
  return s;
}

std::string utc_now() {
  const std::time_t now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  return fmt::format("{:%Y-%m-%dT%H:%M:%SZ}", fmt::gmtime(now));
}

std::string number(double v, std::string_view unit) {
  if (!std::isfinite(v)) return "-";
  return fmt::format("{:.6g}{}{}", v, unit.empty() ? "" : " ", unit);
}

void print_result(const fit::FitResult& r, const std::vector<fit::DataSet>& sets) {
  fmt::print("{:<8} {:>16} {:>16} {:>14} {:>14}  {}\n", "param", "start", "fitted", "+-1 sigma*", "+-1 sigma HAC",
             "identifiable");
  for (const auto& p : r.params) {
    const std::string_view unit = fit::param_unit(p.param);
    fmt::print("{:<8} {:>16} {:>16} {:>14} {:>14}  {}\n", fit::param_name(p.param), number(p.start, unit),
               number(p.fitted, unit), number(p.sigma, unit), number(p.sigma_hac, unit),
               p.identifiable ? "yes" : "no: " + p.why);
  }
  if (!r.params.empty()) {
    fmt::print("* sigma assumes white residuals: a lower bound when they are correlated (model error, drift). "
               "HAC: sandwich estimate with a Newey-West-type correction (Parzen window {} rows; residual lag-1 "
               "autocorrelation {:.3f})\n",
               r.hac_lag, r.residual_lag1_autocorrelation);
  }
  for (std::size_t d = 0; d < r.sets.size(); ++d) {
    const auto& s = r.sets[d];
    fmt::print("{}: {} rows, RMSE {:.2f} mV, initial SOC {:.4f}{}\n", s.name, sets[d].time_s.size(), 1e3 * s.rmse_v,
               s.initial_soc,
               s.initial_soc_free ? fmt::format(" +- {:.4f} (HAC {:.4f}) (fitted)", s.initial_soc_sigma,
                                                s.initial_soc_sigma_hac)
                                  : std::string(" (given)"));
  }
  fmt::print("RMSE {:.2f} mV (start {:.2f} mV); {} iterations, {}\n", 1e3 * r.rmse_v, 1e3 * r.start_rmse_v,
             r.solver.iterations, r.solver.termination);
}

void print_held(const std::vector<fit::HeldParam>& held) {
  if (held.empty()) return;
  std::string list;
  for (const auto& h : held) {
    list += fmt::format("\n  {} = {} ({})", fit::param_name(h.param), number(h.value, fit::param_unit(h.param)), h.why);
  }
  fmt::print("held: not identifiable from these data (kept at the start's value; --free-unidentifiable fits them "
             "anyway):{}\n",
             list);
}

void print_validation(const std::vector<fit::Validation>& rows, const std::string& start_path) {
  fmt::print("held-out files (the fitted model against the start {}):\n", start_path);
  fmt::print("{:<32} {:>7} {:>12} {:>12} {:>10} {:>10}\n", "file", "rows", "start RMSE", "fitted RMSE",
             "start SOC0", "fit SOC0");
  for (const auto& v : rows) {
    fmt::print("{:<32} {:>7} {:>9.2f} mV {:>9.2f} mV {:>10.4f} {:>10.4f}{}\n", v.name, v.rows, 1e3 * v.start_rmse_v,
               1e3 * v.fitted_rmse_v, v.start_initial_soc, v.fitted_initial_soc,
               v.initial_soc_fitted ? "  (initial SOC fitted alone for each)" : "");
  }
}

report::FitReportData report_data(const fit::FitResult& r, const std::vector<fit::DataSet>& sets,
                                  const std::string& title) {
  report::FitReportData data;
  data.title = title;
  data.generated_by = fmt::format("hilstand {}", kVersion);
  data.rmse_v = r.rmse_v;
  data.start_rmse_v = r.start_rmse_v;
  data.solver = fmt::format("{}: {} iterations, {}", r.solver.name, r.solver.iterations, r.solver.termination);
  for (std::size_t d = 0; d < sets.size(); ++d) {
    report::FitReportSet s;
    s.name = sets[d].name;
    s.source = sets[d].source;
    s.sha256 = sets[d].sha256;
    s.time_s = sets[d].time_s;
    s.measured_v = sets[d].voltage_v;
    s.modelled_v = r.sets[d].modelled_v;
    s.rmse_v = r.sets[d].rmse_v;
    data.sets.push_back(std::move(s));
  }
  for (const auto& p : r.params) {
    data.params.push_back({std::string(fit::param_name(p.param)), std::string(fit::param_unit(p.param)), p.start,
                           p.fitted, p.sigma, p.identifiable, p.why});
  }
  return data;
}

// What is about to be written must be a physical battery at the data's
// largest current (model/validity.h); false, with the reason printed, if not.
bool physical_at_data_current(const BatteryParams& fitted, const std::vector<fit::DataSet>& sets,
                              const std::vector<fit::DataSet>& held_out, const std::string& out) {
  ValidityOptions vo;
  for (const auto* group : {&sets, &held_out}) {
    for (const auto& s : *group) {
      const auto i = largest_discharge_current_a(s.current_a);
      if (i && (!vo.discharge_current_a || *i > *vo.discharge_current_a)) vo.discharge_current_a = i;
    }
  }
  const ValidityReport validity = check_validity(fitted, vo);
  if (validity.ok()) return true;
  fmt::print(stderr, "hilstand: the fitted parameters are not a physical battery:\n{}\n{} not written; hold some "
                     "parameters (--free) or fit more data\n",
             validity.message(out, "the fitted parameters"), out);
  return false;
}

int run_fit(const FitArgs& a) {
  if (a.runs.empty() == a.data.empty()) {
    throw InputError("name the data to fit: stored runs (--run ID [--run ID...] [--db FILE] [--pack N]) or recorded "
                     "files (--data FILE...), not both and not neither");
  }
  if (a.initial_soc && !(*a.initial_soc >= 0 && *a.initial_soc <= 1)) {
    throw InputError(fmt::format("--initial-soc {}: must be within 0..1", *a.initial_soc));
  }
  std::error_code ec;
  if (!a.force && std::filesystem::exists(a.out, ec)) {
    throw InputError(a.out, 0, "exists; pass --force to overwrite it");
  }
  fit::FitOptions options;
  const bool auto_free = a.free == "auto";
  options.free = fit::parse_free_list(auto_free ? std::string("all") : a.free);
  if (auto_free && a.free_unidentifiable) {
    throw InputError("--free auto frees what the data identify; --free-unidentifiable asks for the opposite: pass "
                     "one of them");
  }
  options.max_iterations = a.max_iterations;
  const BatteryFile start = load_battery_file(a.battery);

  std::vector<fit::DataSet> sets;
  if (!a.runs.empty()) {
    try {
      for (std::int64_t id : a.runs) sets.push_back(from_run(a, id));
    } catch (const store::StoreError& e) {
      throw InputError(a.db, 0, e.what());
    }
  } else {
    for (const auto& path : a.data) sets.push_back(from_file(path, a, start));
  }
  std::size_t rows = 0;
  for (const auto& s : sets) rows += s.time_s.size();
  {
    std::vector<double> current_a;
    for (const auto& s : sets) current_a.insert(current_a.end(), s.current_a.begin(), s.current_a.end());
    require_valid(start.params, a.battery, {largest_discharge_current_a(current_a)}, "the start parameters");
  }
  if (!a.quiet) {
    fmt::print(stderr, "fitting {} of {} ({} data set{}, {} rows)\n", a.free, a.battery, sets.size(),
               sets.size() == 1 ? "" : "s", rows);
    options.progress = [rows](int iteration, double cost) {
      fmt::print(stderr, "  iteration {:>3}: RMSE {:.2f} mV\n", iteration, 1e3 * std::sqrt(2 * cost / double(rows)));
    };
  }
  std::vector<fit::DataSet> held_out;
  for (const auto& path : a.validate) held_out.push_back(from_file(path, a, start));
  fit::IdentifiedFit identified;
  if (a.free_unidentifiable) {
    identified.result = fit::fit(sets, start.params, options);
    identified.free = options.free;
  } else {
    identified = fit::fit_identifiable(sets, start.params, options);
  }
  const fit::FitResult& r = identified.result;
  print_result(r, sets);
  print_held(identified.held);
  if (!held_out.empty()) print_validation(fit::validate_on(held_out, start.params, r.fitted, options), a.battery);
  if (!r.solver.usable) {
    fmt::print(stderr, "hilstand: the solver found no usable solution ({}); {} not written\n", r.solver.brief, a.out);
    return kExitFailure;
  }
  if (!r.problems.empty()) {
    std::string all;
    for (const auto& p : r.problems) all += "\n  " + p;
    fmt::print(stderr, "hilstand: the fitted parameters are not physical:{}\n{} not written; hold some parameters "
                       "(--free) or fit more data\n", all, a.out);
    return kExitBadInput;
  }

  if (!physical_at_data_current(r.fitted, sets, held_out, a.out)) return kExitBadInput;

  BatteryFile out;
  out.name = start.name.empty() ? "fitted" : start.name + " (fitted)";
  out.kind = start.kind;
  out.params = r.fitted;
  Provenance p;
  p.tool = "hilstand fit";
  p.hilstand_version = kVersion;
  p.date_utc = utc_now();
  p.start = a.battery;
  for (const auto& f : identified.free) p.free.emplace_back(fit::param_name(f));
  p.rmse_v = r.rmse_v;
  p.solver = r.solver.name;
  p.iterations = r.solver.iterations;
  p.termination = r.solver.termination;
  std::string sources;
  for (std::size_t d = 0; d < sets.size(); ++d) {
    p.sources.push_back({sets[d].name, sets[d].source, sets[d].sha256, static_cast<std::int64_t>(sets[d].time_s.size()),
                         r.sets[d].rmse_v, r.sets[d].initial_soc});
    sources += (d ? ", " : "") + sets[d].source;
  }
  std::string freed;
  for (const auto& f : identified.free) freed += (freed.empty() ? "" : ",") + std::string(fit::param_name(f));
  out.source = fmt::format("hilstand fit of {} from {}", freed.empty() ? std::string("no parameter") : freed, sources);
  out.provenance = p;
  const std::string text = format_battery_file(out);
  {
    std::ofstream f(a.out, std::ios::binary | std::ios::trunc);
    if (!f) throw InputError(a.out, 0, "cannot open output file for writing");
    f << "# Written by hilstand fit; an ordinary battery file (src/model/README.md).\n" << text;
    if (!f.flush()) throw InputError(a.out, 0, "could not write the battery file");
  }
  load_battery_file(a.out);  // what every other command will read: it must load
  fmt::print("wrote {}\n", a.out);
  if (!a.report.empty()) {
    std::ofstream f(a.report, std::ios::binary | std::ios::trunc);
    if (!f) throw InputError(a.report, 0, "cannot open the report for writing");
    report::write_fit_report(report_data(r, sets, fmt::format("Fit of {}: {}", a.free, sources)), f);
    if (!f.flush()) throw InputError(a.report, 0, "could not write the report");
    fmt::print("wrote {}\n", a.report);
  }
  return kExitOk;
}

}  // namespace

void add_fit(CLI::App& app, int& exit_code) {
  auto a = std::make_shared<FitArgs>();
  CLI::App* cmd = app.add_subcommand(
      "fit", "Identify battery parameters from a stored run or recorded files (Ceres); write a battery file");
  cmd->add_option("--run", a->runs,
                  "A stored run's id (see hilstand runs): pack N's voltage and the battery current; repeat it to fit "
                  "several runs at once (e.g. --run 1 --run 2)");
  cmd->add_option("--db", a->db, "Results database of --run (default results.db)");
  cmd->add_option("--pack", a->pack, "Which pack of --run, 1-based (default 1)");
  cmd->add_option("--data", a->data,
                  "Recorded files (any format hilstand reads; see --columns): time, current or power, voltage; "
                  "several are fitted at once")
      ->check(CLI::ExistingFile);
  add_data_options(cmd, a->data_args);
  cmd->add_option("--battery", a->battery, "Start parameters (a battery file)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--free", a->free,
                  "Parameters to fit: a comma-separated list of battery-file keys, all, or auto (all that the data "
                  "identify); default q_max,R_s; the rest are held at the start's values. A parameter the data do "
                  "not identify is held too and reported, unless --free-unidentifiable");
  cmd->add_flag("--free-unidentifiable", a->free_unidentifiable,
                "Fit every --free parameter even when the data do not identify it (flagged, written anyway)");
  cmd->add_option("--validate", a->validate,
                  "Held-out recorded files: run the start and the fitted model on each and print both RMSEs "
                  "(initial SOC fitted alone for each unless --initial-soc)")
      ->check(CLI::ExistingFile);
  cmd->add_option("--initial-soc", a->initial_soc,
                  "Initial SOC of every data set (default: the run's setting; for --data, fitted per file)");
  cmd->add_option("-o,--out", a->out, "The fitted battery file to write (TOML)")->required();
  cmd->add_option("--report", a->report, "Also write the fit report (self-contained HTML)");
  cmd->add_flag("--force", a->force, "Overwrite --out when it exists");
  cmd->add_flag("--quiet", a->quiet, "No progress or notes on standard error");
  cmd->add_option("--max-iterations", a->max_iterations, "Solver iteration limit (default 200)")
      ->check(CLI::PositiveNumber);
  cmd->callback([a, &exit_code] {
    if (a->quiet) a->data_args.quiet = true;
    exit_code = run_fit(*a);
  });
}

}  // namespace hilstand::cli
