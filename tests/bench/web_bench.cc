// build/bin/hilstand-bench-web: the live view's figures (drivers/web/README.md,
// "Measured"). Not a Google Benchmark: each part prints what it measured.
//
//   hilstand-bench-web latency [SECONDS]   sample handed to the store -> parsed by an SSE client, 1 and 64 runs
//   hilstand-bench-web draw [SECONDS]      sample handed to the store -> drawn by a headless Chromium page, 1 and 64 runs
//   hilstand-bench-web page [REPEATS]      headless Chromium: navigation start -> the run's figures first drawn
//   hilstand-bench-web ticks [SECONDS [REPEATS]]  tick lateness of a real-time simulated run: no --serve,
//                                          --serve alone, --serve with 10 SSE clients (in turn, REPEATS times)
//   hilstand-bench-web                     all three

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstring>
#include <map>
#include <memory>
#include <regex>
#include <thread>
#include <vector>

#include "store/results_reader.h"
#include "store/store_writer.h"
#include "web/child.h"
#include "web/chromium.h"
#include "web/db_fixture.h"
#include "web/http_client.h"
#include "web/server.h"

namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;
using nlohmann::json;
namespace fs = std::filesystem;
namespace wt = hilstand::web::testing;

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return std::nan("");
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5)];
}

// ---------- latency ----------

// `runs` runs written at 10 Hz through one StoreWriter (as hilstand run's
// store commits them: every 0.5 s of run time), one SSE client per run.
void latency(int runs, double seconds) {
  const hilstand::testing::TempDir tmp("hilstand-bench-web");
  const std::string dir = tmp.path().string();
  const std::string db = dir + "/results.db";
  const long ticks = std::lround(seconds * 10);
  std::vector<std::int64_t> ids;
  // When each sample was handed to the store: [run][tick], ns since the bench's epoch.
  std::vector<std::unique_ptr<std::atomic<std::int64_t>[]>> taken;
  const auto epoch = Clock::now();
  std::vector<std::vector<double>> latencies_ms(static_cast<std::size_t>(runs));
  {
    hilstand::store::WriterOptions wo;
    wo.store.batch_interval_s = 0.5;  // hilstand run's (campaign::run_store_options)
    hilstand::store::StoreWriter writer(db, wo);
    for (int r = 0; r < runs; ++r) {
      hilstand::RunHeader h;
      h.experiment_name = fmt::format("bench-{}", r);
      h.experiment_path = "bench.toml";
      h.hilstand_version = "bench";
      h.stand_identity = "bench";
      h.started_at = std::chrono::system_clock::now();
      ids.push_back(writer.begin_run(h));
      taken.emplace_back(new std::atomic<std::int64_t>[static_cast<std::size_t>(ticks + 1)]);
      for (long k = 0; k <= ticks; ++k) taken.back()[static_cast<std::size_t>(k)] = -1;
    }
    hilstand::web::ServerOptions o;
    o.db_path = db;
    auto server = std::make_unique<hilstand::web::LiveServer>(o);
    std::atomic<bool> done{false};
    std::vector<std::thread> clients;
    for (int r = 0; r < runs; ++r) {
      clients.emplace_back([&, r] {
        wt::EventStream s(server->port(), fmt::format("/events?run={}", ids[static_cast<std::size_t>(r)]));
        std::size_t seen = 0;
        while (!done.load()) {
          s.read(50ms);
          for (; seen < s.events.size(); ++seen) {
            if (s.events[seen].name != "rows") continue;
            const auto now_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - epoch).count();
            const json j = json::parse(s.events[seen].data);
            for (const auto& t : j["samples"]["t"]) {
              const long k = std::lround(t.get<double>() * 10);
              const std::int64_t at = taken[static_cast<std::size_t>(r)][static_cast<std::size_t>(k)].load();
              if (at >= 0) latencies_ms[static_cast<std::size_t>(r)].push_back(static_cast<double>(now_ns - at) / 1e6);
            }
          }
        }
      });
    }
    std::this_thread::sleep_for(500ms);  // every client has its snapshot
    auto next = Clock::now();
    for (long k = 1; k <= ticks; ++k) {
      next += 100ms;
      std::this_thread::sleep_until(next);
      for (int r = 0; r < runs; ++r) {
        hilstand::SampleRow s;
        s.time_s = static_cast<double>(k) * 0.1;
        s.battery_current_a = 20;
        s.string_voltage_v = 40;
        s.pack_voltage_v[0] = s.pack_voltage_v[1] = 20;
        taken[static_cast<std::size_t>(r)][static_cast<std::size_t>(k)] =
            std::chrono::duration_cast<std::chrono::nanoseconds>(Clock::now() - epoch).count();
        writer.add_sample(ids[static_cast<std::size_t>(r)], s);
        for (int p = 1; p <= 2; ++p) writer.add_estimate(ids[static_cast<std::size_t>(r)], {s.time_s, p, 0.9, 0.01});
      }
    }
    std::this_thread::sleep_for(1500ms);  // the last batch commits and is polled
    done = true;
    for (auto& c : clients) c.join();
    const auto stats = server->stats();
    server.reset();
    for (auto id : ids) writer.end_run(id, hilstand::RunOutcome::kCompleted, "bench", std::chrono::system_clock::now());
    fmt::print("  (server: {} polls, {} clients dropped)\n", stats.polls, stats.clients_dropped);
  }
  std::vector<double> all;
  for (auto& v : latencies_ms) all.insert(all.end(), v.begin(), v.end());
  const auto expected = static_cast<std::size_t>(runs) * static_cast<std::size_t>(ticks);
  fmt::print("latency, {} run(s) at 10 Hz for {:.0f} s: {} of {} samples received; p50 {:.0f} ms, p99 {:.0f} ms, max {:.0f} ms\n",
             runs, seconds, all.size(), expected, quantile(all, 0.5), quantile(all, 0.99),
             all.empty() ? std::nan("") : *std::max_element(all.begin(), all.end()));
  std::error_code ec;
  fs::remove_all(dir, ec);
}

// ---------- to the page's draw ----------

// `runs` runs written at 10 Hz as above; one headless Chromium page watches
// the first. The page logs, for each draw, the run times of the samples it
// drew and the wall-clock time uPlot had drawn them (window.hilstandDrawLog);
// the bench knows the wall-clock time it handed each sample to the store.
void draw_latency(int runs, double seconds) {
  const std::string chromium = wt::chromium_path();
  if (chromium.empty()) {
    fmt::print("draw: Chromium is not installed (Debian package chromium, or HILSTAND_CHROMIUM)\n");
    return;
  }
  const hilstand::testing::TempDir tmp("hilstand-bench-draw");
  const std::string dir = tmp.path().string();
  const std::string db = dir + "/results.db";
  const long ticks = std::lround(seconds * 10);
  std::vector<double> taken_ms(static_cast<std::size_t>(ticks + 1), -1);  // run 1's, wall clock
  auto wall_ms = [] {
    return std::chrono::duration<double, std::milli>(std::chrono::system_clock::now().time_since_epoch()).count();
  };
  std::vector<double> latencies;
  {
    hilstand::store::WriterOptions wo;
    wo.store.batch_interval_s = 0.5;
    hilstand::store::StoreWriter writer(db, wo);
    std::vector<std::int64_t> ids;
    for (int r = 0; r < runs; ++r) {
      hilstand::RunHeader h;
      h.experiment_name = fmt::format("bench-{}", r);
      h.experiment_path = "bench.toml";
      h.hilstand_version = "bench";
      h.stand_identity = "bench";
      h.started_at = std::chrono::system_clock::now();
      ids.push_back(writer.begin_run(h));
    }
    hilstand::web::ServerOptions o;
    o.db_path = db;
    auto server = std::make_unique<hilstand::web::LiveServer>(o);
    wt::Chromium c(chromium, dir + "/profile", dir + "/chromium.log");
    const std::string page = c.open_page();
    c.navigate(page, fmt::format("http://127.0.0.1:{}/?run={}", server->port(), ids[0]));
    if (!c.wait_for(page, "document.body.dataset.snapshot === '1'", 30s)) {
      fmt::print("draw: the page did not load\n");
      return;
    }
    auto next = Clock::now();
    for (long k = 1; k <= ticks; ++k) {
      next += 100ms;
      std::this_thread::sleep_until(next);
      for (int r = 0; r < runs; ++r) {
        hilstand::SampleRow s;
        s.time_s = static_cast<double>(k) * 0.1;
        s.battery_current_a = 20;
        s.string_voltage_v = 40;
        s.pack_voltage_v[0] = s.pack_voltage_v[1] = 20;
        if (r == 0) taken_ms[static_cast<std::size_t>(k)] = wall_ms();
        writer.add_sample(ids[static_cast<std::size_t>(r)], s);
        for (int p = 1; p <= 2; ++p) writer.add_estimate(ids[static_cast<std::size_t>(r)], {s.time_s, p, 0.9, 0.01});
      }
    }
    std::this_thread::sleep_for(1500ms);
    const json log = json::parse(c.evaluate(page, "JSON.stringify(window.hilstandDrawLog)").get<std::string>());
    for (const auto& e : log) {
      const long from = std::lround(e[0].get<double>() * 10), to = std::lround(e[1].get<double>() * 10);
      for (long k = std::max(1L, from); k <= std::min(to, ticks); ++k) {
        if (taken_ms[static_cast<std::size_t>(k)] >= 0) latencies.push_back(e[2].get<double>() - taken_ms[static_cast<std::size_t>(k)]);
      }
    }
    server.reset();
    for (auto id : ids) writer.end_run(id, hilstand::RunOutcome::kCompleted, "bench", std::chrono::system_clock::now());
  }
  fmt::print("draw latency, page watching 1 of {} run(s) at 10 Hz for {:.0f} s: {} of {} samples drawn; p50 {:.0f} ms, "
             "p99 {:.0f} ms, max {:.0f} ms\n",
             runs, seconds, latencies.size(), ticks, quantile(latencies, 0.5), quantile(latencies, 0.99),
             latencies.empty() ? std::nan("") : *std::max_element(latencies.begin(), latencies.end()));
  std::error_code ec;
  fs::remove_all(dir, ec);
}

// ---------- first page load ----------

void page_load(int repeats) {
  const std::string chromium = wt::chromium_path();
  if (chromium.empty()) {
    fmt::print("page: Chromium is not installed (Debian package chromium, or HILSTAND_CHROMIUM)\n");
    return;
  }
  wt::TestDb db;
  // A whole paper-length run (810 s at 10 Hz: 8100 samples, 16 200 estimates,
  // a prediction every 30 s), still open, as a page opened at its end finds it.
  const auto run = db.begin("bench-810s", 810);
  db.samples(run, 1, 8100);
  for (int k = 0; k <= 27; ++k) db.prediction(run, 30.0 * k, hilstand::Verdict::kSafe, 0.95);
  db.flush();
  hilstand::web::ServerOptions o;
  o.db_path = db.path();
  hilstand::web::LiveServer server(o);
  const std::string url = fmt::format("http://127.0.0.1:{}/?run={}", server.port(), run);
  {
    // What the browser fetches: the page, then the stream's first events.
    const auto t0 = Clock::now();
    const auto page = wt::request(server.port(), "GET", "/");
    const auto t1 = Clock::now();
    wt::EventStream s(server.port(), fmt::format("/events?run={}", run));
    s.wait([](auto& ev) { return ev.size() >= 2; }, 30s);
    const auto t2 = Clock::now();
    fmt::print("page: GET / {} bytes in {:.1f} ms; /events?run= to its snapshot ({} bytes) parsed by a plain client: "
               "{:.1f} ms\n",
               page.body.size(), std::chrono::duration<double, std::milli>(t1 - t0).count(),
               s.events.size() >= 2 ? s.events[1].data.size() : 0,
               std::chrono::duration<double, std::milli>(t2 - t1).count());
  }
  std::vector<double> ms;
  const std::string dir = db.dir();
  wt::Chromium c(chromium, dir + "/profile", dir + "/chromium.log");
  for (int i = 0; i < repeats; ++i) {
    const std::string page = c.open_page();
    c.navigate(page, url);
    if (!c.wait_for(page, "document.body.dataset.firstDrawMs", 60s)) {
      fmt::print("page: the figures were not drawn within 60 s\n");
      return;
    }
    ms.push_back(std::stod(c.evaluate(page, "document.body.dataset.firstDrawMs").get<std::string>()));
    c.close_page(page);
  }
  std::string each;
  for (double m : ms) each += fmt::format(" {:.0f}", m);
  fmt::print("page: headless Chromium, navigation start to the 7 figures of an 8100-sample run first drawn: median {:.0f} "
             "ms (each:{} ms)\n",
             quantile(ms, 0.5), each);
}

// ---------- tick lateness ----------

struct Lateness {
  std::string summary;
  double median_ms = std::nan(""), p99_ms = std::nan(""), worst_ms = std::nan("");
};

Lateness one_run(double seconds, bool serve, int viewers) {
  const hilstand::testing::TempDir tmp("hilstand-bench-ticks");
  const std::string dir = tmp.path().string();
  ::setenv("HILSTAND_STATE_DIR", (dir + "/state").c_str(), 1);
  const std::string experiment = wt::short_experiment(dir, seconds, seconds / 3);
  const std::string db = dir + "/results.db";
  std::vector<std::string> argv = {wt::binary("hilstand"), "run", experiment, "--db", db, "--real-time", "--quiet"};
  if (serve) {
    argv.push_back("--serve");
    argv.push_back("127.0.0.1:0");
  }
  wt::Child run(argv, dir + "/hilstand.log");
  std::atomic<bool> done{false};
  std::vector<std::thread> clients;
  if (serve) {
    const std::string url = wt::wait_for_url(run, 30s);
    const auto port = wt::url_port(url);
    // Viewers of run 1: wait for its row, then each follows it as a page would.
    for (int i = 0; i < 200; ++i) {
      const auto r = wt::request(port, "GET", "/api/runs/1");
      if (r.status == 200) break;
      std::this_thread::sleep_for(50ms);
    }
    for (int v = 0; v < viewers; ++v) {
      clients.emplace_back([&, port] {
        try {
          wt::EventStream s(port, "/events?run=1");
          while (!done.load() && s.open()) {
            s.read(50ms);
            if (s.events.size() > 100) s.events.clear();
          }
        } catch (const std::exception&) {
          // The run ended and the server with it.
        }
      });
    }
  }
  const int status = run.wait(std::chrono::milliseconds(static_cast<long>(seconds * 1000) + 60000));
  done = true;
  for (auto& c : clients) c.join();
  Lateness out;
  if (status != 0) {
    out.summary = fmt::format("hilstand run exited {}: {}", status, run.output());
  } else {
    const auto r = hilstand::store::ResultsReader(db).query(
        "SELECT detail FROM events WHERE kind = 'info' AND detail LIKE 'tick lateness%'");
    out.summary = r.rows.empty() ? "no lateness recorded" : std::get<std::string>(r.rows[0][0]);
    std::smatch m;
    if (std::regex_search(out.summary, m,
                          std::regex(R"(median ([0-9.]+) ms, 99th percentile ([0-9.]+) ms, worst ([0-9.]+) ms)"))) {
      out.median_ms = std::stod(m[1]);
      out.p99_ms = std::stod(m[2]);
      out.worst_ms = std::stod(m[3]);
    }
  }
  std::error_code ec;
  fs::remove_all(dir, ec);
  return out;
}

void ticks(double seconds, int repeats) {
  // The three set-ups in turn, `repeats` times, so a change in the machine's
  // load falls on all three alike.
  const std::vector<std::tuple<std::string, bool, int>> setups = {
      {"without --serve", false, 0}, {"--serve, no viewer", true, 0}, {"--serve, 10 SSE viewers of the run", true, 10}};
  std::vector<std::vector<Lateness>> results(setups.size());
  for (int r = 0; r < repeats; ++r) {
    for (std::size_t k = 0; k < setups.size(); ++k) {
      const auto& [label, serve, viewers] = setups[k];
      results[k].push_back(one_run(seconds, serve, viewers));
      fmt::print("ticks, {:.0f} s real-time simulated run, {}: {}\n", seconds, label, results[k].back().summary);
    }
  }
  for (std::size_t k = 0; k < setups.size(); ++k) {
    std::vector<double> med, p99, worst;
    for (const auto& l : results[k]) {
      med.push_back(l.median_ms);
      p99.push_back(l.p99_ms);
      worst.push_back(l.worst_ms);
    }
    fmt::print("ticks, {} over {} runs: median of the medians {:.3f} ms, of the 99th percentiles {:.3f} ms, of the "
               "worst {:.3f} ms\n",
               std::get<0>(setups[k]), repeats, quantile(med, 0.5), quantile(p99, 0.5), quantile(worst, 0.5));
  }
}

}  // namespace

int main(int argc, char** argv) {
  ::signal(SIGPIPE, SIG_IGN);
  // tools/bench passes Google Benchmark's flags to every bench: they mean "all" here.
  const std::string what = argc > 1 && std::strncmp(argv[1], "--", 2) != 0 ? argv[1] : "all";
  const double arg = what != "all" && argc > 2 ? std::stod(argv[2]) : 0;
  if (what == "latency" || what == "all") {
    latency(1, arg > 0 ? arg : 30);
    latency(64, arg > 0 ? arg : 30);
  }
  if (what == "draw" || what == "all") {
    draw_latency(1, arg > 0 ? arg : 30);
    draw_latency(64, arg > 0 ? arg : 30);
  }
  if (what == "page" || what == "all") page_load(arg > 0 ? static_cast<int>(arg) : 5);
  const int repeats = what == "ticks" && argc > 3 ? std::stoi(argv[3]) : 1;
  if (what == "ticks" || what == "all") ticks(arg > 0 ? arg : 60, repeats);
  if (what != "all" && what != "latency" && what != "draw" && what != "page" && what != "ticks") {
    fmt::print(stderr, "usage: hilstand-bench-web [latency [SECONDS] | draw [SECONDS] | page [REPEATS] | ticks [SECONDS [REPEATS]]]\n");
    return 2;
  }
  return 0;
}
