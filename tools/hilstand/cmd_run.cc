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
#include <sys/resource.h>
#include <signal.h>
#include <unistd.h>

#include <fmt/format.h>

#include <atomic>
#include <cerrno>
#include <chrono>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <fstream>
#include <algorithm>
#include <cmath>
#include <iostream>
#include <map>
#include <optional>
#include <sstream>
#include <memory>
#include <mutex>
#include <thread>

#include "commands.h"
#include "db_args.h"
#include "analysis/make_analysis.h"
#include "analysis/prediction_pool.h"
#include "campaign/campaign.h"
#include "campaign/unsafe_markers.h"
#include "common/error.h"
#include "experiments/experiment.h"
#include "guard/guard_record.h"
#include "stand/stand_provider.h"
#include "stand/validate_stand.h"
#include "pg/forwarder.h"
#include "store/results_reader.h"
#include "store/results_store.h"
#include "store/sha256.h"
#include "store/store_writer.h"
#include "web/server.h"

namespace hilstand::cli {
namespace {

constexpr int kExitAborted = 3;
constexpr int kExitRunFailed = 4;
constexpr int kExitUnsafe = 5;

struct RunArgs {
  std::string path;
  std::string db;       // --db; else $HILSTAND_DB; else results.db
  std::string journal;  // --journal: the local journal of a run into a lab store
  double forward_wait_s = 30;
  bool real_time = false;
  int reconnects = 0;
  std::string sim;
  bool quiet = false;
  bool acknowledge_unsafe = false;
  std::string channels;  // --channels 1-4
  bool parallel = false;
  LiveViewArgs live;  // --serve, --token-file
};

// The runs of this process that `hilstand stop` may stop one at a time: each
// run's own stop, from its start to its end. Thread-safe (the signal thread
// calls stop()).
class RunStops {
 public:
  void add(std::int64_t run, std::function<void()> stop) {
    const std::lock_guard lock(mutex_);
    stops_[run] = std::move(stop);
  }
  void remove(std::int64_t run) {
    const std::lock_guard lock(mutex_);
    stops_.erase(run);
  }
  bool stop(std::int64_t run) {
    const std::lock_guard lock(mutex_);
    auto it = stops_.find(run);
    if (it == stops_.end()) return false;
    it->second();
    return true;
  }

 private:
  std::mutex mutex_;
  std::map<std::int64_t, std::function<void()>> stops_;
};

// SIGINT and SIGTERM are taken by a thread (sigwait) rather than a handler, so
// the stop request is an ordinary atomic owned here. The runner sees it within
// one tick and stops the stand safely. `hilstand stop`'s signal (carrying a
// run id) stops that run alone.
class SignalWatcher {
 public:
  SignalWatcher(std::atomic<bool>& stop, RunStops& runs) : stop_(stop), runs_(runs) {
    sigemptyset(&set_);
    sigaddset(&set_, SIGINT);
    sigaddset(&set_, SIGTERM);
    sigaddset(&set_, SIGUSR1);  // ours, to end the thread
    sigaddset(&set_, stop_run_signal());
    pthread_sigmask(SIG_BLOCK, &set_, nullptr);
    thread_ = std::thread([this] {
      for (;;) {
        siginfo_t info{};
        const int sig = sigwaitinfo(&set_, &info);
        if (sig < 0) {
          if (errno == EINTR) continue;
          return;
        }
        if (sig == SIGUSR1) return;
        if (sig == stop_run_signal()) {
          const std::int64_t run = info.si_value.sival_int;
          if (runs_.stop(run)) {
            fmt::print(stderr, "\nhilstand: stop requested for run {}; stopping its stand safely\n", run);
          } else {
            fmt::print(stderr, "\nhilstand: a stop for run {}, which is not running here: ignored\n", run);
          }
          continue;
        }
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
  RunStops& runs_;
  sigset_t set_;
  std::thread thread_;
};

// The progress of runs in parallel, compactly: on a terminal a block of one
// line per run (redrawn at most twice a second; with more runs than fit, the
// first ones and a summary of the rest), else a summary line every minute of
// run time. A run's line goes when it has not moved for two seconds (it ended).
class ParallelProgress {
 public:
  explicit ParallelProgress(bool tty) : tty_(tty) {
    if (const char* rows = std::getenv("LINES")) max_rows_ = std::max(3, std::atoi(rows) - 2);
  }

  void update(const experiments::Experiment& e, const Progress& p) {
    const auto now = std::chrono::steady_clock::now();
    Line& line = lines_[{e.stand.channel, e.name}];
    std::string volts;
    for (double v : p.pack_voltage_v) volts += fmt::format(" {:.2f}", v);
    line.text = fmt::format("ch {:>3} {:<16} {:6.1f} / {:.0f} s ({})  packs{} V  {}", e.stand.channel, e.name, p.time_s,
                            p.total_s, progress_extras(e, p.time_s, p.total_s), volts, p.analysis);
    line.time_s = p.time_s;
    line.min_pack_v = p.pack_voltage_v.empty() ? 0.0 : *std::min_element(p.pack_voltage_v.begin(), p.pack_voltage_v.end());
    line.seen = now;
    if (tty_) {
      if (now - drawn_at_ < std::chrono::milliseconds(500)) return;
      draw(now);
    } else if (p.time_s >= next_summary_s_) {
      next_summary_s_ = (std::floor(p.time_s / 60.0) + 1) * 60.0;
      fmt::print(stderr, "{}\n", summary(now));
    }
  }
  // The run has ended: its line goes.
  void ended(const experiments::Experiment& e) {
    lines_.erase({e.stand.channel, e.name});
    if (tty_ && drawn_ > 0) draw(std::chrono::steady_clock::now());
  }
  // Erases the block drawn on the terminal (before another line is printed).
  void clear() {
    if (!tty_ || drawn_ == 0) return;
    fmt::print(stderr, "\033[{}F\033[J", drawn_);
    drawn_ = 0;
  }

 private:
  struct Line {
    std::string text;
    double time_s = 0;
    double min_pack_v = 0;
    std::chrono::steady_clock::time_point seen;
  };
  void forget_ended(std::chrono::steady_clock::time_point now) {
    for (auto it = lines_.begin(); it != lines_.end();) {
      it = now - it->second.seen > std::chrono::seconds(2) ? lines_.erase(it) : std::next(it);
    }
  }
  std::string summary(std::chrono::steady_clock::time_point now) {
    forget_ended(now);
    if (lines_.empty()) return "no run active";
    double lo_t = 1e300, hi_t = -1e300, lo_v = 1e300;
    int lo_ch = 0;
    for (const auto& [key, l] : lines_) {
      lo_t = std::min(lo_t, l.time_s);
      hi_t = std::max(hi_t, l.time_s);
      if (l.min_pack_v < lo_v) {
        lo_v = l.min_pack_v;
        lo_ch = key.first;
      }
    }
    return fmt::format("{} run(s) active, at {:.0f}..{:.0f} s; lowest pack {:.2f} V (channel {})", lines_.size(), lo_t,
                       hi_t, lo_v, lo_ch);
  }
  void draw(std::chrono::steady_clock::time_point now) {
    clear();
    forget_ended(now);
    std::string block;
    int rows = 0;
    const int room = static_cast<int>(lines_.size()) <= max_rows_ ? max_rows_ : max_rows_ - 1;
    for (const auto& [key, l] : lines_) {
      if (rows == room) break;
      block += fmt::format("{}\n", l.text.substr(0, 160));
      ++rows;
    }
    if (static_cast<int>(lines_.size()) > rows) {
      block += fmt::format("... {}\n", summary(now));
      ++rows;
    }
    fmt::print(stderr, "{}", block);
    drawn_ = rows;
    drawn_at_ = now;
  }

  bool tty_;
  int max_rows_ = 20;
  std::map<std::pair<int, std::string>, Line> lines_;  // by channel, then name
  int drawn_ = 0;
  std::chrono::steady_clock::time_point drawn_at_{};
  double next_summary_s_ = 60.0;
};

double quantile_ms(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5)];
}

double cpu_seconds(int who) {
  rusage u{};
  ::getrusage(who, &u);
  auto s = [](const timeval& t) { return static_cast<double>(t.tv_sec) + static_cast<double>(t.tv_usec) * 1e-6; };
  return s(u.ru_utime) + s(u.ru_stime);
}

// What a parallel campaign cost: the loop's ticks and their lateness, the
// device round trips, the predictions, the store, the CPU of this process and
// of the simulators it started (measured, for the figures).
void print_parallel_figures(const CampaignResult& result, const analysis::PredictionPool& pool,
                            const store::StoreWriter& writer, std::chrono::steady_clock::duration wall) {
  const auto& o = result.orchestrator;
  fmt::print(stderr, "hilstand: {} run(s) in parallel, at most {} at once: {} ticks, {} device calls in {} batches\n",
             result.runs.size(), o.most_runs, o.ticks, o.device_calls, o.device_batches);
  if (!o.tick_lateness_ms.empty()) {
    const auto late = [&](double ms) {
      return std::count_if(o.tick_lateness_ms.begin(), o.tick_lateness_ms.end(), [ms](double l) { return l > ms; });
    };
    fmt::print(stderr, "hilstand: {}; ticks over 10 ms late: {}, over 50 ms: {}; the 10 Hz schedule moved {:.0f} ms on "
               "late ticks\n",
               lateness_summary(o.tick_lateness_ms), late(10), late(50), o.schedule_drift_ms);
  }
  fmt::print(stderr, "hilstand: the loop's work per tick (every run's calls and analysis): median {:.2f} ms, 99th "
             "percentile {:.2f} ms, worst {:.2f} ms\n",
             quantile_ms(o.tick_work_ms, 0.5), quantile_ms(o.tick_work_ms, 0.99), quantile_ms(o.tick_work_ms, 1.0));
  int skipped = 0;
  for (const auto& r : result.runs) skipped += r.predictions_skipped;
  const auto ps = pool.stats();
  fmt::print(stderr, "hilstand: predictions: {} made on {} worker(s), {} skipped (one still running when the next fell "
             "due), {} stale (waited over {} ms)\n",
             ps.run, pool.workers(), skipped, ps.stale, pool.max_wait().count());
  const auto ws = writer.stats();
  fmt::print(stderr, "hilstand: store: {} rows in {} commits, commit median {:.1f} ms, 99th percentile {:.1f} ms\n",
             ws.rows_committed, ws.commits, quantile_ms(ws.commit_ms, 0.5), quantile_ms(ws.commit_ms, 0.99));
  const double wall_s = std::chrono::duration<double>(wall).count();
  const double self_s = cpu_seconds(RUSAGE_SELF), sims_s = cpu_seconds(RUSAGE_CHILDREN);
  fmt::print(stderr, "hilstand: CPU over {:.1f} s: this process {:.1f} s ({:.0f} % of one core), the simulator(s) {:.1f} s "
             "({:.0f} %)\n",
             wall_s, self_s, 100 * self_s / wall_s, sims_s, 100 * sims_s / wall_s);
}

std::string fmt_opt(const std::optional<double>& v, const char* spec) {
  return v ? fmt::format(fmt::runtime(spec), *v) : std::string("-");
}

int run_run(const RunArgs& a) {
  // Into a lab store (PostgreSQL), the runs are written to a local journal
  // first, as to any results file, and forwarded from there: the stand never
  // waits on the network, and a run's outcome is reported once its rows are
  // durable in the journal, whatever the server does.
  const std::string target = results_db(a.db);
  const bool lab_store = pg::is_postgres_url(target);
  std::string db = target;
  if (lab_store) {
    db = a.journal.empty() ? (state_dir() / fmt::format("journal-{}.db",
                                                        store::sha256_hex(pg::url_without_password(target)).substr(0, 12)))
                                 .string()
                           : a.journal;
    std::error_code ec;
    std::filesystem::create_directories(std::filesystem::absolute(db).parent_path(), ec);
  } else if (!a.journal.empty()) {
    throw InputError("--journal is for a run into a lab store (--db postgresql://...); "
                                  "a run into an SQLite file writes that file directly");
  }
  // Validate everything before anything is opened or energised.
  const std::vector<int> channels =
      a.channels.empty() ? std::vector<int>{} : experiments::parse_channel_list(a.channels, "--channels");
  experiments::Campaign campaign = load_checked_plan(a.path, channels);
  if (a.parallel) campaign.parallel = true;
  check_live_view_args(a.live);
  const bool tty = isatty(STDERR_FILENO) == 1;
  {
    // A warning, not a refusal: the run is still the operator's to make. Said
    // once however many runs it concerns (one experiment on many channels).
    std::vector<std::pair<std::string, int>> warnings;
    for (const auto& e : campaign.experiments) {
      for (const auto& w : experiments::replay_warnings(e)) {
        const std::string line = fmt::format("{}: {}", e.name, w);
        auto it = std::find_if(warnings.begin(), warnings.end(), [&](const auto& x) { return x.first == line; });
        if (it == warnings.end()) {
          warnings.emplace_back(line, 1);
        } else {
          ++it->second;
        }
      }
    }
    for (const auto& [line, n] : warnings) {
      fmt::print(stderr, "hilstand: warning: {}{}\n", line, n > 1 ? fmt::format(" ({} runs)", n) : std::string());
    }
  }

  // A stand an earlier stop could not make safe is not energised again until
  // the operator says it has been looked at.
  const UnsafeMarkers markers;
  const UnsafeStands unsafe = check_unsafe_stands(markers, campaign.experiments, a.acknowledge_unsafe);
  for (const auto& key : unsafe.acknowledged) {
    fmt::print(stderr, "hilstand: the unsafe stop on {} is acknowledged (--acknowledge-unsafe); marker removed\n", key);
  }
  if (!unsafe.refused.empty()) {
    fmt::print(stderr,
               "hilstand: refusing to start: an earlier run left a stand unsafe (its stop could not show that no "
               "resistor is across the string)\n");
    for (const auto& m : unsafe.refused) fmt::print(stderr, "{}(marker {})\n", m.marker, m.file.string());
    fmt::print(stderr,
               "Check the stand before anything else: the relay board keeps its relays, so power-cycle it or "
               "disconnect the resistor bank, measure that no current flows through the string, and check that the "
               "cycler channel is off. Then run again with --acknowledge-unsafe.\n");
    return kExitUnsafe;
  }

  // A file-size limit (ulimit -f) must be a store error that stops the stand
  // safely, not SIGXFSZ killing the controller with the current flowing.
  ::signal(SIGXFSZ, SIG_IGN);
  // Before any thread starts (the store's writer, the prediction workers): a
  // thread started earlier would not have the stop signals blocked, and one
  // delivered to it would kill the controller with the current flowing.
  std::atomic<bool> stop{false};
  RunStops run_stops;
  SignalWatcher signals(stop, run_stops);

  // One connection either way: one after another through the store, in
  // parallel through its writer (which commits every run's rows together).
  std::optional<store::ResultsStore> store;
  std::optional<store::StoreWriter> writer;
  if (campaign.parallel) {
    store::WriterOptions wo;
    wo.store = run_store_options();
    writer.emplace(db, wo);
  } else {
    store.emplace(db, run_store_options());
  }
  const auto& report = writer ? writer->open_report() : store->open_report();
  for (auto id : report.interrupted_runs) {
    fmt::print(stderr, "hilstand: run {} was left open by a process that died: marked interrupted (quick_check: {})\n",
               id, report.quick_check);
  }
  // The forwarder runs beside the stand from here on: it also forwards what
  // an earlier run left in this journal.
  std::optional<pg::BackgroundForwarder> forwarder;
  if (lab_store) {
    fmt::print(stderr, "hilstand: journal {}, forwarded to {}\n", std::filesystem::absolute(db).string(),
               pg::url_without_password(target));
    forwarder.emplace(db, target);
  }
  // --serve: the live view, on its own thread and connection. Its Stop for
  // one run is `hilstand stop`'s for that run; for all, Ctrl-C's.
  const auto live = start_live_view(
      a.live, db, [&run_stops](std::int64_t run) { return run_stops.stop(run); }, [&stop] { stop.store(true); });

  report_new_guardian_records(db);
  MacNetStandOptions stand_options;
  stand_options.sim_executable = a.sim.empty() ? default_sim_path() : a.sim;
  stand_options.real_time = a.real_time;
  stand_options.guardian = {default_guard_path(), guard::records_dir_for(db).string()};
  MacNetStandProvider stands(stand_options);

  CampaignOptions options;
  options.max_reconnects = a.reconnects;
  // Real time or not: decided once, from the opened stand.
  // Runs in parallel share the machine's prediction workers.
  // A prediction may wait for a worker up to the shortest prediction interval
  // of the runs (the next one is due then; at 256 runs all due at once a burst
  // takes seconds to clear), and the workers yield to the loop (nice 10).
  std::optional<analysis::PredictionPool> pool;
  if (campaign.parallel) {
    std::chrono::milliseconds interval{30000};
    for (const auto& e : campaign.experiments) {
      const auto ms = std::chrono::milliseconds(std::llround(e.prognoser.prediction_interval_s * 1000));
      if (ms.count() > 0) interval = std::min(interval, ms);
    }
    pool.emplace(0, std::max(interval, std::chrono::milliseconds(1000)), 10);
  }
  options.make_analysis = [&pool](const experiments::Experiment& e, bool real_time) -> std::unique_ptr<LiveAnalysis> {
    return analysis::make_live_analysis(e, real_time ? analysis::Timing::kRealTime : analysis::Timing::kInline,
                                        pool ? &*pool : nullptr);
  };
  options.log = [&](const std::string& line) {
    if (tty && !a.quiet) fmt::print(stderr, "\r\033[K");
    fmt::print(stderr, "{}\n", line);
  };
  double last_logged_s = -1e9;
  ParallelProgress board(tty);
  options.progress = [&](const experiments::Experiment& e, const Progress& p) {
    if (a.quiet) return;
    if (campaign.parallel) {
      board.update(e, p);
      return;
    }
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

  options.started = [&](std::int64_t run, std::function<void()> stop_run) { run_stops.add(run, std::move(stop_run)); };
  options.ended = [&](const experiments::Experiment& e, const CampaignRun& run) {
    run_stops.remove(run.run_id);
    if (campaign.parallel) board.ended(e);
  };
  if (campaign.parallel) {
    options.log = [&](const std::string& line) {
      if (!a.quiet) board.clear();
      fmt::print(stderr, "{}\n", line);
    };
  }
  CampaignResult result;
  if (campaign.parallel) {
    const auto wall_start = std::chrono::steady_clock::now();
    {
      MacNetParallelStands parallel_stands(stand_options);
      result = run_campaign_parallel(campaign, *writer, parallel_stands, options, stop);
    }  // the simulators have stopped: their CPU time is ours to read
    print_parallel_figures(result, *pool, *writer, std::chrono::steady_clock::now() - wall_start);
  } else {
    result = run_campaign(campaign, *store, stands, options, stop);
  }
  if (tty && !a.quiet) {
    board.clear();
    fmt::print(stderr, "\r\033[K");
  }

  // The summary comes from the database itself: what is reported is what was stored.
  store::ResultsReader reader(db);
  const auto summaries = reader.list_runs();
  fmt::print("{:>4}  {:<14} {:<11} {:>9} {:>9} {:>13} {:>9}  {}\n", "run", "name", "outcome", "duration", "final SOC",
             "first unsafe", "R_p est", "reason");
  int exit_code = kExitOk;
  for (const auto& run : result.runs) {
    const store::RunSummary* s = nullptr;
    for (const auto& candidate : summaries) {
      if (candidate.id == run.run_id) s = &candidate;
    }
    const std::string outcome(to_string(run.result.outcome));
    fmt::print("{:>4}  {:<14} {:<11} {:>9} {:>9} {:>13} {:>9}  {}\n", run.run_id, run.name, outcome,
               s ? fmt_opt(s->duration_s, "{:.1f} s") : "-", s ? fmt_opt(s->final_soc, "{:.3f}") : "-",
               s ? fmt_opt(s->first_unsafe_time_s, "{:.0f} s") : "-",
               s ? fmt_opt(s->rp_estimate_ohm, "{:.2f} ohm") : "-", run.result.reason);
    if (run.result.outcome == RunOutcome::kAborted && exit_code == kExitOk) exit_code = kExitAborted;
    if (run.result.outcome == RunOutcome::kFailed && exit_code != kExitUnsafe) exit_code = kExitRunFailed;
    if (run.result.outcome == RunOutcome::kUnsafeStop) exit_code = kExitUnsafe;
    if (const auto marked = mark_if_unsafe(markers, campaign, run, db)) {
      if (!marked->written) {
        fmt::print(stderr, "hilstand: could not write the unsafe-stand marker {}: the next run will not know\n",
                   markers.path(marked->key).string());
      }
      fmt::print(stderr,
                 "hilstand: {}: {}\nThe next run on this stand refuses to start until it is checked and "
                 "acknowledged with --acknowledge-unsafe.\n",
                 marked->key, run.result.reason);
    }
  }
  if (result.stopped && exit_code == kExitOk) exit_code = kExitAborted;
  if (!lab_store) {
    fmt::print("results: {}{}\n", std::filesystem::absolute(db).string(),
               result.campaign_id ? fmt::format(" (campaign {})", result.campaign_id) : "");
    return exit_code;
  }
  // Every row is durable in the journal; the outcome above stands whatever
  // the server does. Wait a while for the forwarder, then say where things are.
  const std::string url = pg::url_without_password(target);
  const bool forwarded = forwarder->drain(std::chrono::steady_clock::now() +
                                          std::chrono::milliseconds(static_cast<long>(a.forward_wait_s * 1000)));
  const pg::ForwarderStatus fs = forwarder->status();
  forwarder.reset();
  fmt::print("results: {}{} (journal {})\n", url,
             result.campaign_id ? fmt::format(", campaign {} of the journal", result.campaign_id) : "",
             std::filesystem::absolute(db).string());
  if (!forwarded) {
    fmt::print(stderr,
               "hilstand: not every run is on {} yet ({}); every row is safe in the journal {}. They are forwarded "
               "by the next `hilstand run` into this store, or now by `hilstand sync --from {} --to {}`; "
               "`hilstand runs --db {}` shows which.\n",
               url, fs.last_error.empty() ? "still forwarding" : fs.last_error, std::filesystem::absolute(db).string(),
               std::filesystem::absolute(db).string(), url, std::filesystem::absolute(db).string());
  }
  return exit_code;
}

}  // namespace

void add_run(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<RunArgs>();
  CLI::App* cmd = app.add_subcommand("run", "Run an experiment or a campaign on a real or simulated stand");
  cmd->add_option("FILE", args->path, "Experiment or campaign file (TOML)")->required()->check(CLI::ExistingFile);
  cmd->add_option("--db", args->db,
                  "Results database: an SQLite file, created if missing, or a lab store postgresql://user@host/dbname "
                  "(then journaled locally and forwarded). Default: $HILSTAND_DB, else results.db");
  cmd->add_option("--journal", args->journal,
                  "With --db postgresql://...: the local journal (default: one per store in the state directory, "
                  "$HILSTAND_STATE_DIR or ~/.local/state/hilstand)");
  cmd->add_option("--forward-wait", args->forward_wait_s,
                  "With a lab store: seconds to wait at the end for the journal to reach the server (default 30)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_flag("--real-time", args->real_time,
                "Run a simulated rig on the wall clock instead of as fast as possible (virtual time)");
  cmd->add_option("--reconnect", args->reconnects, "Reconnect a lost link up to N times and resume (default 0: abort)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--sim", args->sim, "The hilstand-sim executable (default: beside hilstand)");
  cmd->add_flag("--quiet", args->quiet, "No progress lines");
  cmd->add_option("--channels", args->channels,
                  "Run on these channels (e.g. 1-4 or 1,3,5-8) instead of the file's: a campaign is scheduled onto "
                  "them; a single experiment runs on each of them at once");
  cmd->add_flag("--parallel", args->parallel,
                "Run a campaign's experiments at once, each on its own channel (as parallel = true in the file)");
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

}  // namespace hilstand::cli
