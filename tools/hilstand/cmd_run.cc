// hilstand run: an experiment or a whole campaign against a real or simulated
// stand, recorded in the results database.
//
// Exit status: 0 every run completed (profile done, or the cut-off reached as
// planned); 3 a run was aborted by the operator (Ctrl-C, SIGTERM); 4 a run
// failed (device, link, store, limit, a reading not believed); 5 a stop could
// not make a stand safe (unsafe_stop: a resistor may still be across a string),
// or a stand was left so by an earlier run and not acknowledged; 2 the file did
// not validate (nothing was written, nothing energised); 1 anything else.
//
// An unsafe stop leaves a marker for its stand in the state directory
// ($HILSTAND_STATE_DIR, else $XDG_STATE_HOME/hilstand, else
// ~/.local/state/hilstand), keyed by the stand (cycler URI and channel; for a
// simulated rig, the rig file and channel). It lives there, not in the results
// database, because the stand outlives any one database: the next run on that
// stand refuses to start, whatever --db it names, until the operator has looked
// and passes --acknowledge-unsafe.

#include <pthread.h>
#include <signal.h>
#include <unistd.h>

#include <fmt/format.h>

#include <atomic>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>
#include <memory>
#include <thread>

#include "commands.h"
#include "analysis/make_analysis.h"
#include "campaign/campaign.h"
#include "common/error.h"
#include "experiments/experiment.h"
#include "stand/stand_provider.h"
#include "stand/validate_stand.h"
#include "store/results_reader.h"
#include "store/results_store.h"
#include "web/server.h"

namespace hilstand::cli {
namespace {

constexpr int kExitAborted = 3;
constexpr int kExitRunFailed = 4;
constexpr int kExitUnsafe = 5;

struct RunArgs {
  std::string path;
  std::string db = "results.db";
  bool real_time = false;
  int reconnects = 0;
  std::string sim;
  bool quiet = false;
  bool acknowledge_unsafe = false;
  LiveViewArgs live;  // --serve, --token-file
};

// "This stand was left unsafe": one file per stand in the state directory.
class UnsafeMarkers {
 public:
  UnsafeMarkers() : dir_(state_dir()) {}

  static std::string stand_key(const experiments::Experiment& e) {
    if (e.stand.kind == experiments::StandSpec::Kind::kSimulatedRig) {
      std::error_code ec;
      const auto rig = std::filesystem::weakly_canonical(e.stand.rig_path, ec);
      return fmt::format("rig {} channel {}", ec ? e.stand.rig_path : rig.string(), e.stand.channel);
    }
    return fmt::format("cycler {} channel {}", e.stand.cycler_uri, e.stand.channel);
  }
  // What the marker of `key` says, if there is one.
  std::optional<std::string> find(const std::string& key) const {
    std::ifstream in(path(key));
    if (!in) return std::nullopt;
    std::stringstream text;
    text << in.rdbuf();
    return text.str();
  }
  void write(const std::string& key, const std::string& what) const {
    std::error_code ec;
    std::filesystem::create_directories(dir_, ec);
    std::ofstream out(path(key));
    out << "stand: " << key << "\n" << what << "\n";
    out.close();
    if (!out) {
      fmt::print(stderr, "hilstand: could not write the unsafe-stand marker {}: the next run will not know\n",
                 path(key).string());
    }
  }
  void remove(const std::string& key) const {
    std::error_code ec;
    std::filesystem::remove(path(key), ec);
  }
  std::filesystem::path path(const std::string& key) const {
    // FNV-1a: a stable name for any key (a std::hash may differ between builds).
    std::uint64_t h = 14695981039346656037ULL;
    for (unsigned char c : key) h = (h ^ c) * 1099511628211ULL;
    return dir_ / fmt::format("unsafe-stand-{:016x}.txt", h);
  }

 private:
  static std::filesystem::path state_dir() {
    if (const char* d = std::getenv("HILSTAND_STATE_DIR"); d && *d) return d;
    if (const char* d = std::getenv("XDG_STATE_HOME"); d && *d) return std::filesystem::path(d) / "hilstand";
    if (const char* d = std::getenv("HOME"); d && *d) return std::filesystem::path(d) / ".local/state/hilstand";
    return std::filesystem::current_path() / ".hilstand-state";
  }
  std::filesystem::path dir_;
};

// SIGINT and SIGTERM are taken by a thread (sigwait) rather than a handler, so
// the stop request is an ordinary atomic owned here. The runner sees it within
// one tick and stops the stand safely.
class SignalWatcher {
 public:
  explicit SignalWatcher(std::atomic<bool>& stop) : stop_(stop) {
    sigemptyset(&set_);
    sigaddset(&set_, SIGINT);
    sigaddset(&set_, SIGTERM);
    sigaddset(&set_, SIGUSR1);  // ours, to end the thread
    pthread_sigmask(SIG_BLOCK, &set_, nullptr);
    thread_ = std::thread([this] {
      for (;;) {
        int sig = 0;
        if (sigwait(&set_, &sig) != 0 || sig == SIGUSR1) return;
        stop_.store(true);
        const char msg[] = "\nhilstand: stop requested; stopping the stand safely\n";
        (void)!write(STDERR_FILENO, msg, sizeof msg - 1);
      }
    });
  }
  ~SignalWatcher() {
    pthread_kill(thread_.native_handle(), SIGUSR1);
    thread_.join();
    pthread_sigmask(SIG_UNBLOCK, &set_, nullptr);
  }
  SignalWatcher(const SignalWatcher&) = delete;
  SignalWatcher& operator=(const SignalWatcher&) = delete;

 private:
  std::atomic<bool>& stop_;
  sigset_t set_;
  std::thread thread_;
};

std::string fmt_opt(const std::optional<double>& v, const char* spec) {
  return v ? fmt::format(fmt::runtime(spec), *v) : std::string("-");
}

int run_run(const RunArgs& a) {
  // Validate everything before anything is opened or energised.
  const experiments::Campaign campaign = load_checked_plan(a.path);
  check_live_view_args(a.live);
  const bool tty = isatty(STDERR_FILENO) == 1;
  for (const auto& e : campaign.experiments) {  // a warning, not a refusal: the run is still the operator's to make
    for (const auto& w : experiments::replay_warnings(e)) fmt::print(stderr, "hilstand: warning: {}: {}\n", e.name, w);
  }

  // A stand an earlier stop could not make safe is not energised again until
  // the operator says it has been looked at.
  const UnsafeMarkers markers;
  bool refused = false;
  for (const auto& e : campaign.experiments) {
    const std::string key = UnsafeMarkers::stand_key(e);
    const auto marker = markers.find(key);
    if (!marker) continue;
    if (a.acknowledge_unsafe) {
      markers.remove(key);
      fmt::print(stderr, "hilstand: the unsafe stop on {} is acknowledged (--acknowledge-unsafe); marker removed\n", key);
      continue;
    }
    if (!refused) {
      fmt::print(stderr,
                 "hilstand: refusing to start: an earlier run left a stand unsafe (its stop could not show that no "
                 "resistor is across the string)\n");
    }
    refused = true;
    fmt::print(stderr, "{}(marker {})\n", *marker, markers.path(key).string());
  }
  if (refused) {
    fmt::print(stderr,
               "Check the stand before anything else: the relay board keeps its relays, so power-cycle it or "
               "disconnect the resistor bank, measure that no current flows through the string, and check that the "
               "cycler channel is off. Then run again with --acknowledge-unsafe.\n");
    return kExitUnsafe;
  }

  // A file-size limit (ulimit -f) must be a store error that stops the stand
  // safely, not SIGXFSZ killing the controller with the current flowing.
  ::signal(SIGXFSZ, SIG_IGN);
  store::ResultsStore store(a.db, run_store_options());
  const auto& report = store.open_report();
  for (auto id : report.interrupted_runs) {
    fmt::print(stderr, "hilstand: run {} was left open by a process that died: marked interrupted (quick_check: {})\n",
               id, report.quick_check);
  }
  std::atomic<bool> stop{false};
  SignalWatcher signals(stop);
  // --serve: the live view, on its own thread and connection. Its Stop is the
  // stop Ctrl-C makes; runs go one at a time here, so a running run the page
  // names is the one running.
  const auto live = start_live_view(a.live, a.db, [&stop](std::int64_t) { stop.store(true); return true; },
                                    [&stop] { stop.store(true); });

  MacNetStandOptions stand_options;
  stand_options.sim_executable = a.sim.empty() ? default_sim_path() : a.sim;
  stand_options.real_time = a.real_time;
  MacNetStandProvider stands(stand_options);

  CampaignOptions options;
  options.max_reconnects = a.reconnects;
  // Real time or not: decided once, from the opened stand.
  options.make_analysis = [](const experiments::Experiment& e, bool real_time) -> std::unique_ptr<LiveAnalysis> {
    auto live = analysis::make_live_analysis(e, real_time ? analysis::Timing::kRealTime : analysis::Timing::kInline);
    // For tests only (read here and nowhere else): every prediction that many
    // milliseconds slower, to show that a real-time run does not wait for them.
    if (const char* delay = std::getenv("HILSTAND_TEST_PREDICTION_DELAY_MS")) {
      live->slow_predictions_for_tests(std::chrono::milliseconds(std::strtol(delay, nullptr, 10)));
    }
    return live;
  };
  options.log = [&](const std::string& line) {
    if (tty && !a.quiet) fmt::print(stderr, "\r\033[K");
    fmt::print(stderr, "{}\n", line);
  };
  double last_logged_s = -1e9;
  options.progress = [&](const experiments::Experiment& e, const Progress& p) {
    if (a.quiet) return;
    std::string volts;
    for (double v : p.pack_voltage_v) volts += fmt::format(" {:.2f}", v);
    const std::string step = p.step.empty() ? std::string() : fmt::format("  {}", p.step);
    const std::string line = fmt::format("{}: {:6.1f} / {:.0f} s ({}){}  packs{} V  {}", e.name, p.time_s, p.total_s,
                                         progress_extras(e, p.time_s, p.total_s), step, volts, p.analysis);
    if (tty) {
      fmt::print(stderr, "\r\033[K{}", line);
    } else if (p.time_s - last_logged_s >= 30.0 || p.time_s < last_logged_s) {
      fmt::print(stderr, "{}\n", line);
      last_logged_s = p.time_s;
    }
  };

  const CampaignResult result = run_campaign(campaign, store, stands, options, stop);
  if (tty && !a.quiet) fmt::print(stderr, "\r\033[K");

  // The summary comes from the database itself: what is reported is what was stored.
  store::ResultsReader reader(a.db);
  const auto summaries = reader.list_runs();
  fmt::print("{:>4}  {:<14} {:<11} {:>9} {:>9} {:>13} {:>9}  {}\n", "run", "name", "outcome", "duration", "final SOC",
             "first unsafe", "R_p est", "reason");
  int exit_code = kExitOk;
  for (const auto& run : result.runs) {
    const store::RunSummary* s = nullptr;
    for (const auto& candidate : summaries) {
      if (candidate.id == run.run_id) s = &candidate;
    }
    const std::string outcome(store::to_string(run.result.outcome));
    fmt::print("{:>4}  {:<14} {:<11} {:>9} {:>9} {:>13} {:>9}  {}\n", run.run_id, run.name, outcome,
               s ? fmt_opt(s->duration_s, "{:.1f} s") : "-", s ? fmt_opt(s->final_soc, "{:.3f}") : "-",
               s ? fmt_opt(s->first_unsafe_time_s, "{:.0f} s") : "-",
               s ? fmt_opt(s->rp_estimate_ohm, "{:.2f} ohm") : "-", run.result.reason);
    if (run.result.outcome == RunOutcome::kAborted && exit_code == kExitOk) exit_code = kExitAborted;
    if (run.result.outcome == RunOutcome::kFailed && exit_code != kExitUnsafe) exit_code = kExitRunFailed;
    if (run.result.outcome == RunOutcome::kUnsafeStop) {
      exit_code = kExitUnsafe;
      for (const auto& e : campaign.experiments) {
        if (e.name != run.name) continue;
        const std::string key = UnsafeMarkers::stand_key(e);
        markers.write(key, fmt::format("run {} ({}) in {}: {}", run.run_id, run.name,
                                       std::filesystem::absolute(a.db).string(), run.result.reason));
        fmt::print(stderr,
                   "hilstand: {}: {}\nThe next run on this stand refuses to start until it is checked and "
                   "acknowledged with --acknowledge-unsafe.\n",
                   key, run.result.reason);
        break;
      }
    }
  }
  if (result.stopped && exit_code == kExitOk) exit_code = kExitAborted;
  fmt::print("results: {}{}\n", std::filesystem::absolute(a.db).string(),
             result.campaign_id ? fmt::format(" (campaign {})", result.campaign_id) : "");
  return exit_code;
}

}  // namespace

void add_run(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<RunArgs>();
  CLI::App* cmd = app.add_subcommand("run", "Run an experiment or a campaign on a real or simulated stand");
  cmd->add_option("FILE", args->path, "Experiment or campaign file (TOML)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--db", args->db, "Results database (SQLite), created if missing");
  cmd->add_flag("--real-time", args->real_time,
                "Run a simulated rig on the wall clock instead of as fast as possible (virtual time)");
  cmd->add_option("--reconnect", args->reconnects, "Reconnect a lost link up to N times and resume (default 0: abort)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--sim", args->sim, "The hilstand-sim executable (default: beside hilstand)");
  cmd->add_flag("--quiet", args->quiet, "No progress lines");
  add_live_view_options(cmd, args->live);
  cmd->add_flag("--acknowledge-unsafe", args->acknowledge_unsafe,
                "Start even though an earlier run left this stand unsafe (exit 5, unsafe_stop): say so only after "
                "checking that no resistor is across the string and the channel is off");
  cmd->footer(
      "Exit status: 0 every run completed; 2 the file did not validate; 3 aborted by the operator; 4 a run failed; "
      "5 a stop could not make the stand safe (unsafe_stop), or an earlier one did and was not acknowledged; 1 "
      "anything else.");
  cmd->callback([args, &exit_code] { exit_code = run_run(*args); });
}

std::string default_sim_path() {
  std::error_code ec;
  const auto self = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::string("hilstand-sim") : (self.parent_path() / "hilstand-sim").string();
}

}  // namespace hilstand::cli
