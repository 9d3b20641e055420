// The lab store's figures (drivers/pg/README.md): stands journaling runs into
// SQLite and forwarding them to a real PostgreSQL server (a throwaway one on
// loopback, fsync on), measured, printed. Not a Google Benchmark: each figure
// is one long measurement.
//
//   hilstand-bench-forward ingest --stands N --channels C --seconds S [--fast]
//       N stand processes, each with its own journal (StoreWriter) of C runs
//       and its own forwarder. Paced (default): every run at 10 Hz on the wall
//       clock, a sample and two pack estimates a tick, three predictions every
//       2 s, an event every 10 s (the row mix of a real run); prints rows/s
//       reaching the server and the forward lag (a sample's wall-clock age
//       when the server first has it, sampled every 0.5 s per stand) at
//       p50/p99/max in steady state (after the first 5 s). --fast: the runs
//       as fast as the journal takes them, for the most rows/s.
//   hilstand-bench-forward outage --channels C --outage-s T [--warmup-s W --after-s A]
//       One stand with C runs at 10 Hz; after W s the server crashes (every
//       process killed, no checkpoint) and is started again T s later; prints
//       how long the forwarder took to catch up (lag back under 2 s), the
//       rows on the server against the journal (lost, duplicated) once the
//       runs have ended.

#include <fmt/format.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <thread>
#include <vector>

#include "pg/forwarder.h"
#include "pg/pg_schema.h"
#include "pg/pg_connection.h"
#include "run_row_mix.h"
#include "store/store_writer.h"
#include "support/pg_server.h"

namespace {

using namespace hilstand;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5)];
}

double wall_s() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

// One tick of one run: the rows a real run writes (run_row_mix.h), its event posted.
// time_s is wall-clock seconds since `epoch_s`, so the server's newest time_s tells the lag.
std::int64_t tick(store::StoreWriter& w, std::int64_t run, int t, double time_s) {
  std::int64_t rows = bench::add_tick_rows(w, run, t, time_s);
  if (bench::tick_has_event(t)) {
    w.post_event(run, {time_s, EventKind::kInfo, "checkpoint"});
    ++rows;
  }
  return rows;
}

struct StandResult {
  std::int64_t rows_written = 0;
  std::int64_t rows_on_server = 0;  // of this stand's runs, after the drain
  std::int64_t duplicates = 0;
  double written_s = 0;             // wall time of writing
  double drain_s = 0;               // from the runs' end until the server had everything
  std::vector<double> lag_s;        // steady-state samples
  double catch_up_s = -1;           // outage: from the restart until the lag was under 2 s again
  std::int64_t rows_server_at_end_of_writing = 0;
};

struct StandPlan {
  std::string journal, url;
  int channels = 1;
  double seconds = 30;
  bool fast = false;
  double epoch_s = 0;
  int stand = 0;
  // Outage (stand 0 only): the server is crashed at outage_at_s and started again outage_s later.
  testing::TestPostgres* server = nullptr;
  double outage_at_s = -1, outage_s = 0;
};

StandResult run_stand(const StandPlan& plan) {
  StandResult r;
  store::WriterOptions wo;
  wo.store.batch_interval_s = 0.5;
  store::StoreWriter writer(plan.journal, wo);
  std::vector<std::int64_t> runs;
  for (int c = 0; c < plan.channels; ++c) {
    RunHeader h;
    h.experiment_name = fmt::format("stand{}-ch{}", plan.stand, c + 1);
    h.experiment_path = "bench.toml";
    h.experiment_text = "[experiment]\n";
    h.hilstand_version = "bench";
    h.stand_identity = fmt::format("bench stand {}", plan.stand);
    h.started_at = std::chrono::system_clock::now();
    h.stand_host = "bench";
    h.channel = c + 1;
    runs.push_back(writer.begin_run(h));
  }
  pg::BackgroundForwarder forwarder(plan.journal, plan.url);

  // Lag: the newest sample of the stand's first run on the server against the wall clock.
  std::atomic<bool> sampling{true};
  std::atomic<bool> outage_over{false};
  std::atomic<double> restarted_at{-1};
  // The forwarder goes through the runs in id order, so the last run is the
  // last to catch up: the lag is the worse of the first and the last run's.
  std::thread sampler([&] {
    std::unique_ptr<pg::Connection> c;
    std::vector<std::string> uuids;
    {
      store::Database j(plan.journal, store::OpenMode::kReadOnly);
      store::Statement s(j, "SELECT uuid FROM runs WHERE id IN ((SELECT MIN(id) FROM runs), (SELECT MAX(id) FROM runs))",
                         "bench");
      while (s.step()) uuids.push_back(s.column_text(0));
    }
    while (sampling) {
      std::this_thread::sleep_for(500ms);
      try {
        if (!c) c = std::make_unique<pg::Connection>(plan.url, pg::ConnectOptions{.connect_timeout = 1s});
        double lag = 0;
        bool all = true;
        for (const auto& uuid : uuids) {
          pg::Result m = c->exec_params(
              "SELECT max(s.time_s) FROM samples s JOIN runs r ON r.id = s.run_id WHERE r.uuid = $1",
              {pg::param(uuid)}, "bench: lag");
          if (m.is_null(0, 0)) {
            all = false;
            continue;
          }
          lag = std::max(lag, wall_s() - plan.epoch_s - m.real(0, 0));
        }
        if (!all) continue;
        const double now = wall_s() - plan.epoch_s;
        if (now > 5 && (plan.outage_at_s < 0 || now < plan.outage_at_s)) r.lag_s.push_back(lag);
        if (restarted_at >= 0 && r.catch_up_s < 0 && lag < 2.0) r.catch_up_s = now - restarted_at;
      } catch (const std::exception&) {
        c.reset();
      }
    }
  });
  std::thread outage;
  if (plan.server && plan.outage_at_s >= 0) {
    outage = std::thread([&] {
      std::this_thread::sleep_for(std::chrono::duration<double>(plan.outage_at_s));
      plan.server->kill();
      fmt::print(stderr, "bench: server crashed at {:.0f} s\n", wall_s() - plan.epoch_s);
      std::this_thread::sleep_for(std::chrono::duration<double>(plan.outage_s));
      plan.server->start();
      restarted_at = wall_s() - plan.epoch_s;
      fmt::print(stderr, "bench: server started again at {:.0f} s\n", restarted_at.load());
      outage_over = true;
    });
  }

  const auto start = Clock::now();
  int t = 0;
  for (;;) {
    const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
    if (elapsed >= plan.seconds) break;
    const double time_s = wall_s() - plan.epoch_s;
    for (auto run : runs) r.rows_written += tick(writer, run, t, plan.fast ? t * 0.1 : time_s);
    ++t;
    if (!plan.fast) std::this_thread::sleep_until(start + std::chrono::milliseconds(100 * t));
  }
  r.written_s = std::chrono::duration<double>(Clock::now() - start).count();
  const double writing_ended_at = wall_s() - plan.epoch_s;
  if (outage.joinable()) outage.join();
  for (auto run : runs) writer.end_run(run, RunOutcome::kCompleted, "", std::chrono::system_clock::now());
  r.rows_written += 0;  // the run ends are rows of runs, not data rows
  const auto drain_start = Clock::now();
  const bool drained = forwarder.drain(Clock::now() + 1200s);
  r.drain_s = std::chrono::duration<double>(Clock::now() - drain_start).count();
  sampling = false;
  sampler.join();
  // Not caught up while the runs went on: it was by the end of the drain.
  if (restarted_at >= 0 && r.catch_up_s < 0) r.catch_up_s = writing_ended_at - restarted_at + r.drain_s;
  if (!drained) fmt::print(stderr, "bench: stand {} did not drain: {}\n", plan.stand, forwarder.status().last_error);

  pg::Connection c(plan.url);
  std::string ids;
  {
    store::Database j(plan.journal, store::OpenMode::kReadOnly);
    store::Statement s(j, "SELECT uuid FROM runs", "bench");
    while (s.step()) ids += fmt::format("{}'{}'", ids.empty() ? "" : ",", s.column_text(0));
  }
  for (const char* table : {"samples", "estimates", "predictions", "events"}) {
    r.rows_on_server += c.exec(fmt::format("SELECT COUNT(*) FROM {} x JOIN runs r ON r.id = x.run_id WHERE r.uuid IN ({})",
                                           table, ids),
                               "bench: count")
                            .int64(0, 0);
    r.duplicates += c.exec(fmt::format("SELECT COUNT(*) - COUNT(DISTINCT (x.run_id, x.source_rowid)) FROM {} x "
                                       "JOIN runs r ON r.id = x.run_id WHERE r.uuid IN ({})",
                                       table, ids),
                           "bench: duplicates")
                        .int64(0, 0);
  }
  return r;
}

void write_result(const std::string& path, const StandResult& r) {
  std::ofstream out(path);
  out << r.rows_written << ' ' << r.rows_on_server << ' ' << r.duplicates << ' ' << r.written_s << ' ' << r.drain_s
      << ' ' << r.catch_up_s << ' ' << r.lag_s.size();
  for (double l : r.lag_s) out << ' ' << l;
  out << '\n';
}

StandResult read_result(const std::string& path) {
  std::ifstream in(path);
  StandResult r;
  std::size_t n = 0;
  in >> r.rows_written >> r.rows_on_server >> r.duplicates >> r.written_s >> r.drain_s >> r.catch_up_s >> n;
  r.lag_s.resize(n);
  for (auto& l : r.lag_s) in >> l;
  return r;
}

std::string arg(int argc, char** argv, const char* name, const char* fallback) {
  for (int i = 2; i + 1 < argc; ++i) {
    if (std::strcmp(argv[i], name) == 0) return argv[i + 1];
  }
  return fallback;
}
bool flag(int argc, char** argv, const char* name) {
  for (int i = 2; i < argc; ++i) {
    if (std::strcmp(argv[i], name) == 0) return true;
  }
  return false;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || (std::strcmp(argv[1], "ingest") != 0 && std::strcmp(argv[1], "outage") != 0)) {
    fmt::print(stderr, "usage: hilstand-bench-forward ingest --stands N --channels C --seconds S [--fast]\n"
                       "       hilstand-bench-forward outage --channels C --outage-s T [--warmup-s W] [--after-s A]\n");
    return 2;
  }
  const bool outage = std::strcmp(argv[1], "outage") == 0;
  const int stands = outage ? 1 : std::stoi(arg(argc, argv, "--stands", "1"));
  const int channels = std::stoi(arg(argc, argv, "--channels", outage ? "256" : "16"));
  const bool fast = flag(argc, argv, "--fast");
  const double warmup = std::stod(arg(argc, argv, "--warmup-s", "30"));
  const double outage_s = std::stod(arg(argc, argv, "--outage-s", "600"));
  const double after = std::stod(arg(argc, argv, "--after-s", "60"));
  const double seconds = outage ? warmup + outage_s + after : std::stod(arg(argc, argv, "--seconds", "30"));

  testing::TestPostgres server;
  server.create_database("lab");
  const std::string url = server.url("lab");
  {
    pg::Connection c(url);  // the schema once, before the stands race for it
    pg::check_and_migrate(c, true);
  }
  std::string dir_pattern = (std::filesystem::temp_directory_path() / "hilstand-bench-fwd-XXXXXX").string();
  const std::string dir = ::mkdtemp(dir_pattern.data());
  const double epoch = wall_s();
  std::vector<StandResult> results;
  const auto start = Clock::now();
  if (outage) {
    StandPlan p{.journal = dir + "/journal0.db", .url = url, .channels = channels, .seconds = seconds, .fast = false,
                .epoch_s = epoch, .stand = 0, .server = &server, .outage_at_s = warmup, .outage_s = outage_s};
    results.push_back(run_stand(p));
  } else {
    std::vector<pid_t> children;
    for (int s = 0; s < stands; ++s) {
      const pid_t pid = ::fork();
      if (pid == 0) {
        StandPlan p{.journal = fmt::format("{}/journal{}.db", dir, s), .url = url, .channels = channels,
                    .seconds = seconds, .fast = fast, .epoch_s = epoch, .stand = s};
        try {
          write_result(fmt::format("{}/result{}.txt", dir, s), run_stand(p));
          ::_exit(0);
        } catch (const std::exception& e) {
          fmt::print(stderr, "stand {}: {}\n", s, e.what());
          ::_exit(1);
        }
      }
      children.push_back(pid);
    }
    for (pid_t pid : children) {
      int status = 0;
      ::waitpid(pid, &status, 0);
      if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) fmt::print(stderr, "bench: a stand failed\n");
    }
    for (int s = 0; s < stands; ++s) results.push_back(read_result(fmt::format("{}/result{}.txt", dir, s)));
  }
  const double total_s = std::chrono::duration<double>(Clock::now() - start).count();

  std::int64_t written = 0, on_server = 0, dups = 0;
  double drain = 0, written_s = 0;
  std::vector<double> lags;
  for (const auto& r : results) {
    written += r.rows_written;
    on_server += r.rows_on_server;
    dups += r.duplicates;
    drain = std::max(drain, r.drain_s);
    written_s = std::max(written_s, r.written_s);
    lags.insert(lags.end(), r.lag_s.begin(), r.lag_s.end());
  }
  fmt::print("{} {} stand(s) x {} channels, {:.0f} s of writing{}\n", outage ? "outage:" : "ingest:", stands, channels,
             written_s, fast ? " as fast as the journals take it" : " at 10 Hz per channel");
  fmt::print("  data rows written to the journals: {} ({:.0f} rows/s)\n", written, written / written_s);
  fmt::print("  on the server after the drain: {} (lost: {}, duplicated: {}); the drain after the runs ended: {:.1f} s\n",
             on_server, written - on_server, dups, drain);
  fmt::print("  rows/s reaching the server, from the first row to the drain: {:.0f}\n", on_server / total_s);
  if (!lags.empty() && !fast) {  // --fast stamps run time, not the wall clock: no lag to tell
    fmt::print("  forward lag (a sample's age when the server first has it; {} samples): p50 {:.2f} s, p99 {:.2f} s, "
               "max {:.2f} s\n",
               lags.size(), quantile(lags, 0.5), quantile(lags, 0.99), *std::max_element(lags.begin(), lags.end()));
  }
  if (outage) {
    fmt::print("  outage of {:.0f} s: caught up (the first and the last run's lag under 2 s, or the drain done) {} "
               "after the restart\n",
               outage_s,
               results[0].catch_up_s >= 0 ? fmt::format("{:.1f} s", results[0].catch_up_s) : std::string("never"));
  }
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
  return 0;
}
