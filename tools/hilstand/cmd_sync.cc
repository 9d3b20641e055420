// hilstand sync: forwards a stand's journal (or any results file) to the lab
// store on PostgreSQL, for a stand that was offline or a run that ended before
// its rows reached the server. Exactly once: what the server has is skipped.

#include <fmt/format.h>

#include <chrono>
#include <filesystem>
#include <memory>

#include "commands.h"
#include "common/error.h"
#include "pg/forwarder.h"
#include "store/results_store.h"

namespace hilstand::cli {

void add_sync(CLI::App& app, int& exit_code) {
  struct Args {
    std::string from;
    std::string to;
    bool quiet = false;
  };
  auto a = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand("sync", "Forward the runs of a local results file to a lab store (PostgreSQL)");
  cmd->add_option("--from", a->from, "The local file: a stand's journal, or any hilstand results database")
      ->required()
      ->check(CLI::ExistingFile);
  cmd->add_option("--to", a->to, "The lab store, postgresql://user@host/dbname")->required();
  cmd->add_flag("--quiet", a->quiet, "No progress lines");
  cmd->footer("Exit status: 0 every run is on the server; 1 the server or the file failed (nothing is lost: run it "
              "again); 2 bad arguments.");
  cmd->callback([a, &exit_code] {
    if (!pg::is_postgres_url(a->to)) {
      throw InputError(fmt::format("--to {}: expected a PostgreSQL URL, postgresql://user@host/dbname", a->to));
    }
    // A file nobody writes may hold runs its writer left open: the store marks
    // them interrupted on open (and migrates an older file), as the next run
    // would; a file a run is writing is only read.
    if (!store::writer_active(a->from)) {
      store::ResultsStore marking(a->from);
      for (auto id : marking.open_report().interrupted_runs) {
        fmt::print(stderr, "hilstand: run {} was left open by a process that died: marked interrupted\n", id);
      }
    } else {
      fmt::print(stderr, "hilstand: a run is writing {}: forwarding what it has committed so far\n", a->from);
    }
    const std::string url = pg::url_without_password(a->to);
    pg::Forwarder f(a->from, a->to);
    std::int64_t rows = 0, created = 0, ended = 0;
    const auto start = std::chrono::steady_clock::now();
    try {
      for (;;) {
        const pg::ForwardPass p = f.pass();
        rows += p.rows;
        created += p.runs_created;
        ended += p.runs_ended;
        if (!a->quiet && !p.caught_up) {
          fmt::print(stderr, "hilstand: {} rows forwarded so far\n", rows);
        }
        if (p.caught_up) break;
      }
    } catch (const store::StoreError& e) {
      fmt::print(stderr, "hilstand: {}\nhilstand: {} rows were forwarded before the failure; nothing is lost: the rest "
                 "stays in {} and goes on the next sync\n", e.what(), rows, a->from);
      exit_code = kExitFailure;
      return;
    }
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    int still_running = 0;
    const auto state = f.state();
    for (const auto& r : state) still_running += r.outcome == RunOutcome::kRunning ? 1 : 0;
    fmt::print("{}: {} runs; {} new on the server, {} ended there now; {} rows forwarded in {:.1f} s{}\n", url,
               state.size(), created, ended, rows, s,
               still_running ? fmt::format("; {} still running (their rows so far are there)", still_running) : "");
    exit_code = kExitOk;
  });
}

}  // namespace hilstand::cli
