// hilstand runs / show / export / query: reading the results database, an
// SQLite file or PostgreSQL (db_args.h decides). Every connection is
// read-only, so these are safe while a run is writing.

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>

#include "commands.h"
#include "common/error.h"
#include "data/bdf_writer.h"
#include "db_args.h"
#include "store/results_reader.h"
#include "run_args.h"

namespace hilstand::cli {
namespace {

using store::QueryResult;
using store::ResultsReader;
using store::RunSummary;
using store::Value;

constexpr const char* kDefaultDb = "";  // results_db(): --db, else HILSTAND_DB, else results.db

Value opt(const std::optional<double>& v) { return v ? Value(*v) : Value(); }
Value opt(const std::optional<std::int64_t>& v) { return v ? Value(*v) : Value(); }

// The runs as `hilstand runs` lists them; with a journal's "forwarded" column
// (drivers/pg/README.md) when the database is one.
QueryResult runs_table(const std::vector<RunSummary>& runs,
                       const std::map<std::int64_t, ResultsReader::Forwarded>& forwarded) {
  QueryResult r;
  // Whose run it is last: where it ran (a lab store holds many stands' runs).
  r.columns = {"id",         "campaign_id", "name",       "outcome",          "reason",
               "started_at_utc", "duration_s", "final_soc", "first_unsafe_time_s", "rp_estimate_ohm",
               "stand_host", "cycler_serial", "channel"};
  if (!forwarded.empty()) r.columns.push_back("forwarded");
  for (const auto& s : runs) {
    r.rows.push_back({s.id, opt(s.campaign_id), s.name, std::string(to_string(s.outcome)), s.reason, s.started_at_utc,
                      opt(s.duration_s), opt(s.final_soc), opt(s.first_unsafe_time_s), opt(s.rp_estimate_ohm),
                      s.stand_host, s.cycler_serial, opt(s.channel)});
    if (!forwarded.empty()) {
      const auto it = forwarded.find(s.id);
      // "yes": the server has the run, every row and its end; "not yet": it
      // has not (or not all, or not its end: a run still going is "not yet").
      r.rows.back().push_back(it != forwarded.end() && it->second.end_forwarded ? "yes" : "not yet");
    }
  }
  return r;
}

void require_format(const std::string& format, std::initializer_list<std::string_view> allowed) {
  for (auto a : allowed) {
    if (format == a) return;
  }
  throw InputError(fmt::format("--format {}: expected one of {}", format, fmt::join(allowed, ", ")));
}

void write(const QueryResult& r, const std::string& format) {
  if (format == "json") {
    store::write_json(r, std::cout);
  } else if (format == "csv") {
    store::write_csv(r, std::cout);
  } else {
    store::write_table(r, std::cout);
  }
}

// Store errors on the read side are bad input (a wrong --db, a bad query): exit 2.
template <typename F>
int reading(const std::string& db, F&& f) {
  try {
    const std::unique_ptr<ResultsReader> reader = open_results_reader(db);
    return f(*reader);
  } catch (const store::StoreError& e) {
    fmt::print(stderr, "hilstand: {}\n", e.what());
    return kExitBadInput;
  }
}

std::string or_dash(const std::optional<double>& v, std::string_view unit = "") {
  return v ? fmt::format("{:.6g}{}", *v, unit) : std::string("-");
}

}  // namespace

void add_runs(CLI::App& app, int& exit_code) {
  struct Args {
    std::string db = kDefaultDb;
    std::string format = "table";
    bool active = false;
    store::RunFilter filter;
  };
  auto a = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand("runs", "List the runs in a results database");
  cmd->add_option("--host", a->filter.host, "Only the runs of this host (the stand's computer, as `show` names it)");
  cmd->add_option("--stand", a->filter.stand,
                  "Only the runs of this stand: its cycler's serial, or a part of its name or address "
                  "(\"tcp://192.168.1.20\", the rig file)");
  cmd->add_option("--since", a->filter.since,
                  "Only the runs started at or after this: a date (2026-12-01) or a UTC time (2026-12-01T08:00:00Z)");
  cmd->add_option("--db", a->db, kDbHelp);
  cmd->add_option("--format", a->format, "table or json");
  cmd->add_flag("--active", a->active,
                "Only the runs still being written, one line each by channel: run time, pack voltages, relay, the "
                "latest verdict (read while they run)");
  cmd->callback([a, &exit_code] {
    require_format(a->format, {"table", "json"});
    store::check_since(a->filter.since);
    exit_code = reading(a->db, [&](ResultsReader& reader) {
      if (a->active) {
        const auto r = reader.active_runs();
        if (a->format == "json") {
          store::write_json(r, std::cout);
        } else if (r.rows.empty()) {
          fmt::print("no run is being written in {}\n", reader.path());
        } else {
          store::write_table(r, std::cout);
        }
        return kExitOk;
      }
      const auto runs = reader.list_runs(a->filter);
      const auto forwarded = reader.forwarding();
      if (a->format == "json") {
        store::write_json(runs_table(runs, forwarded), std::cout);
      } else if (runs.empty()) {
        const store::RunFilter& f = a->filter;
        const bool filtered = !f.host.empty() || !f.stand.empty() || !f.since.empty();
        fmt::print("no runs in {}{}\n", reader.path(), filtered ? " match --host, --stand and --since as given" : "");
      } else {
        store::write_table(runs_table(runs, forwarded), std::cout);
        std::size_t behind = 0;
        std::string target;
        for (const auto& s : runs) {
          const auto it = forwarded.find(s.id);
          if (it == forwarded.end() || !it->second.end_forwarded) ++behind;
          if (it != forwarded.end()) target = it->second.target;
        }
        if (!forwarded.empty() && behind > 0) {
          fmt::print("{} run(s) not yet wholly on {}: forwarded by the next `hilstand run` into that store, or by "
                     "`hilstand sync --from {} --to {}`\n",
                     behind, target, reader.path(), target);
        }
      }
      print_guardian_records(reader.path(), 0);
      return kExitOk;
    });
  });
}

void add_show(CLI::App& app, int& exit_code) {
  struct Args {
    std::string db = kDefaultDb;
    std::int64_t run = 0;
  };
  auto a = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand("show", "Show one run: header, summary, row counts and events");
  add_run_argument(cmd, a->run);
  cmd->add_option("--db", a->db, kDbHelp);
  cmd->callback([a, &exit_code] {
    exit_code = reading(a->db, [&](ResultsReader& reader) {
      const auto d = reader.show_run(a->run);
      if (!d) {
        fmt::print(stderr, "hilstand: no run {} in {} (see hilstand runs --db {})\n", a->run, reader.path(), reader.path());
        return kExitBadInput;
      }
      const RunSummary& s = d->summary;
      fmt::print("run {}: {}\n", s.id, s.name);
      if (s.campaign_id) fmt::print("  campaign          {} (position {})\n", *s.campaign_id, s.campaign_position.value_or(0));
      const std::string why = d->end_kind == EndKind::kNone ? s.reason
                              : s.reason.empty()                ? std::string(to_string(d->end_kind))
                                                                : fmt::format("{}: {}", to_string(d->end_kind), s.reason);
      fmt::print("  outcome           {}{}\n", to_string(s.outcome), why.empty() ? "" : " (" + why + ")");
      fmt::print("  started / ended   {} / {}\n", s.started_at_utc, s.ended_at_utc.empty() ? "-" : s.ended_at_utc);
      fmt::print("  experiment        {} (sha256 {})\n", d->experiment_path, d->experiment_sha256);
      fmt::print("  hilstand          {}\n  stand             {}\n", d->hilstand_version, d->stand_identity);
      const store::RunsRow record = reader.run(a->run);
      fmt::print("  uuid              {}\n", record.uuid.empty() ? "-" : record.uuid);
      fmt::print("  host              {}\n", record.stand_host.empty() ? "-" : record.stand_host);
      fmt::print("  cycler serial     {}\n", record.cycler_serial.empty() ? "-" : record.cycler_serial);
      fmt::print("  channel           {}\n", record.channel ? fmt::format("{}", *record.channel) : "-");
      if (s.seed) fmt::print("  seed              {}\n", *s.seed);
      fmt::print("  duration          {}\n", or_dash(s.duration_s, " s"));
      fmt::print("  final SOC         {}\n", or_dash(s.final_soc));
      fmt::print("  first unsafe      {}\n", or_dash(s.first_unsafe_time_s, " s"));
      fmt::print("  first detection   {}\n", or_dash(s.first_detection_time_s, " s"));
      fmt::print("  cut-off           {}\n", or_dash(s.cutoff_time_s, " s"));
      fmt::print("  R_p estimate      {}\n", or_dash(s.rp_estimate_ohm, " ohm"));
      for (const auto& e : s.rp_episodes) {
        fmt::print("  R_p episode {}     {} from {:.1f} s to {:.1f} s\n", e.episode, or_dash(e.R_p_ohm, " ohm"),
                   e.first_time_s, e.last_time_s);
      }
      print_guardian_records(reader.path(), s.id);
      fmt::print("  rows              {} samples, {} estimates, {} predictions, {} parasitic, {} events\n",
                 s.sample_count, d->estimate_count, d->prediction_count, d->parasitic_count, d->event_count);
      const std::vector<store::StoredInput> inputs = reader.run_inputs(a->run);
      if (inputs.empty()) {
        fmt::print("inputs: none stored (the run was recorded before schema version 7)\n");
      } else {
        fmt::print("inputs (every file the run read, stored with it: role, sha256, bytes, path as the run used it):\n");
        for (const auto& in : inputs) {
          fmt::print("  {:<18} {}  {:>9}  {}\n", to_string(in.file.role), in.sha256, in.file.content.size(),
                     in.file.path);
        }
      }
      if (!d->steps.rows.empty()) {
        fmt::print("procedure steps (when each began and ended, and why):\n");
        store::write_table(d->steps, std::cout);
      }
      if (!d->events.rows.empty()) {
        fmt::print("events (the run's and the live analysis's):\n");
        store::write_table(d->events, std::cout);
      }
      // Each analysis of the samples: the live one, then re-analyses (hilstand reprocess).
      store::QueryResult analyses;
      analyses.columns = {"analysis", "name",         "kind",         "created_at_utc", "estimates",
                          "predictions", "first_unsafe_s", "detection_s", "R_p_ohm", "final_soc"};
      for (const auto& an : d->analyses) {
        analyses.rows.push_back({an.id, an.name, std::string(to_string(an.kind)), an.created_at_utc, an.estimate_count, an.prediction_count,
                                 opt(an.first_unsafe_time_s), opt(an.first_detection_time_s),
                                 opt(an.rp_estimate_ohm), opt(an.final_soc)});
      }
      fmt::print("analyses (pick one with --analysis ID|NAME in report, metrics, export):\n");
      store::write_table(analyses, std::cout);
      for (const auto& an : d->analyses) {
        if (an.kind != AnalysisKind::kLive) fmt::print("  {} {}: {}\n", an.id, an.name, an.settings_json);
      }
      return kExitOk;
    });
  });
}

// "2026-12-18T16:45:00.123Z" (how the store writes times) as seconds since 1970.
std::optional<double> utc_seconds(const std::string& text) {
  std::tm tm{};
  int ms = 0;
  if (std::sscanf(text.c_str(), "%d-%d-%dT%d:%d:%d.%dZ", &tm.tm_year, &tm.tm_mon, &tm.tm_mday, &tm.tm_hour, &tm.tm_min,
                  &tm.tm_sec, &ms) != 7) {
    return std::nullopt;
  }
  tm.tm_year -= 1900;
  tm.tm_mon -= 1;
  return static_cast<double>(timegm(&tm)) + ms / 1000.0;
}

// --format bdf: the run's samples as Battery Data Format CSV, one file per
// pack (its voltage, the battery current), in out_dir; never over a file.
int export_bdf(ResultsReader& reader, std::int64_t run, const std::string& out_dir) {
  namespace fs = std::filesystem;
  if (out_dir.empty()) throw InputError("--format bdf writes one file per pack: give the directory with --out-dir");
  const store::RunsRow info = reader.run(run);
  const std::vector<SampleRow> samples = reader.samples(run);
  std::size_t packs = 0;
  for (const auto& r : samples) {
    for (std::size_t k = 0; k < r.pack_voltage_v.size(); ++k) {
      if (!std::isnan(r.pack_voltage_v[k])) packs = std::max(packs, k + 1);
    }
  }
  if (packs == 0) throw InputError(fmt::format("run {} has no pack voltages to export", run));
  fs::create_directories(out_dir);
  const std::optional<double> unix_start = utc_seconds(info.started_at_utc);
  auto file = [&](std::size_t k) { return fs::path(out_dir) / fmt::format("run{}-pack{}.bdf.csv", run, k + 1); };
  for (std::size_t k = 0; k < packs; ++k) {  // all checked before any is written
    if (fs::exists(file(k))) {
      throw InputError(file(k).string(), 0,
                       "exists: hilstand does not write over it; remove it or give another --out-dir");
    }
  }
  for (std::size_t k = 0; k < packs; ++k) {
    const fs::path path = file(k);
    std::ofstream out(path, std::ios::binary);
    if (!out) throw InputError(path.string(), 0, "cannot open for writing");
    data::BdfWriter bdf(out, unix_start);
    std::size_t without_voltage = 0, cycler_current = 0;
    for (const auto& r : samples) {
      const double v = r.pack_voltage_v[k];
      double i = r.battery_current_a;
      if (std::isnan(i)) {
        i = r.cycler_current_a;  // no battery current measured: the cycler's is the packs'
        ++cycler_current;
      }
      if (std::isnan(v) || std::isnan(i)) {
        ++without_voltage;
        continue;
      }
      bdf.row(r.time_s, v, i);
    }
    out.close();
    if (!out) throw InputError(path.string(), 0, "write error");
    fmt::print(stderr, "wrote {} ({} rows", path.string(), bdf.rows());
    if (without_voltage > 0) fmt::print(stderr, "; {} samples without a reading left out", without_voltage);
    if (cycler_current > 0) fmt::print(stderr, "; the cycler's current in {} rows without the battery's", cycler_current);
    fmt::print(stderr, ")\n");
  }
  return kExitOk;
}

void add_export(CLI::App& app, int& exit_code) {
  struct Args {
    std::string db = kDefaultDb;
    std::int64_t run = 0;
    std::string table = "samples";
    std::string format = "csv";
    std::string analysis;
    std::string out_dir;
  };
  auto a = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand(
      "export", "Write one table of one run as CSV or JSON to standard output, or its samples as Battery Data Format "
                "files (one per pack)");
  add_run_argument(cmd, a->run);
  cmd->add_option("--table", a->table, "samples, events, estimates, predictions, parasitic or steps");
  cmd->add_option("--format", a->format,
                  "csv or json; or bdf: the samples as Battery Data Format CSV, DIR/run<ID>-pack<N>.bdf.csv");
  cmd->add_option("--out-dir", a->out_dir, "For --format bdf: the directory of the files (made if missing)");
  cmd->add_option("--analysis", a->analysis,
                  "For estimates, predictions, parasitic and events: which analysis (id or name; default the live one)");
  cmd->add_option("--db", a->db, kDbHelp);
  cmd->callback([a, &exit_code] {
    require_format(a->format, {"csv", "json", "bdf"});
    if (a->format == "bdf" && a->table != "samples") {
      throw InputError(fmt::format("--format bdf exports the samples, not --table {}", a->table));
    }
    const auto table = store::parse_export_table(a->table);
    if (!table) {
      throw InputError(fmt::format("--table {}: expected samples, events, estimates, predictions, parasitic or steps", a->table));
    }
    exit_code = reading(a->db, [&](ResultsReader& reader) {
      if (!reader.show_run(a->run)) {
        fmt::print(stderr, "hilstand: no run {} in {} (see hilstand runs --db {})\n", a->run, reader.path(), reader.path());
        return kExitBadInput;
      }
      if (a->format == "bdf") return export_bdf(reader, a->run, a->out_dir);
      write(reader.export_table(a->run, *table, reader.find_analysis(a->run, a->analysis).id), a->format);
      return kExitOk;
    });
  });
}

void add_query(CLI::App& app, int& exit_code) {
  struct Args {
    std::string db = kDefaultDb;
    std::string sql;
    std::string format = "table";
    double timeout_s = 0;  // 0: no limit
  };
  auto a = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand(
      "query", "Run one read-only SQL statement on the results database (tables and views: src/store/SCHEMA.md)");
  cmd->add_option("SQL", a->sql, "One SQL statement, e.g. \"SELECT * FROM run_summary\"")->required();
  cmd->add_option("--db", a->db, kDbHelp);
  cmd->add_option("--format", a->format, "table, csv or json");
  cmd->add_option("--timeout", a->timeout_s,
                  "Stop the query after this many seconds (exit status 1; the rows printed so far stay printed)")
      ->check(CLI::NonNegativeNumber);
  cmd->callback([a, &exit_code] {
    require_format(a->format, {"table", "csv", "json"});
    exit_code = reading(a->db, [&](ResultsReader& reader) {
      // Rows are printed as SQLite steps them: a query over millions of rows holds one.
      std::unique_ptr<store::RowSink> sink = a->format == "json"  ? store::json_sink(std::cout)
                                             : a->format == "csv" ? store::csv_sink(std::cout)
                                                                  : store::table_sink(std::cout);
      std::function<bool()> stop;
      const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(a->timeout_s);
      if (a->timeout_s > 0) stop = [deadline] { return std::chrono::steady_clock::now() >= deadline; };
      try {
        reader.query(a->sql, *sink, stop,
                     std::chrono::milliseconds(static_cast<std::int64_t>(std::ceil(a->timeout_s * 1000))));
      } catch (const store::StoreError& e) {
        if ((e.sqlite_code() & 0xff) != SQLITE_INTERRUPT) throw;
        std::cout.flush();
        fmt::print(stderr, "hilstand: the query ran longer than --timeout {} s and was stopped (nothing was changed; "
                           "narrow it with WHERE or LIMIT, or give a longer --timeout)\n",
                   a->timeout_s);
        return kExitFailure;
      }
      return kExitOk;
    });
  });
}

}  // namespace hilstand::cli
