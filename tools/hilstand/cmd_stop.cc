// hilstand stop RUN [--db FILE]: asks the `hilstand run` that is writing FILE
// to stop run RUN alone, as Ctrl-C stops all of them: output off, relays open,
// the stop verified, the run `aborted`; the process's other runs go on.
//
// The request is a signal to that process (stop_run_signal(), a real-time
// signal carrying the run id; sigqueue(3)), so it needs the same user. The
// process is found as the one whose command is `hilstand run` and which has
// FILE open; nothing is written anywhere.

#include <signal.h>
#include <unistd.h>

#include <fmt/format.h>

#include <cerrno>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "commands.h"
#include "common/error.h"
#include "pg/pg_connection.h"
#include "store/results_reader.h"
#include "run_args.h"

namespace hilstand::cli {
namespace {

namespace fs = std::filesystem;

// argv of process `pid`, empty when it is gone or not ours to read.
std::vector<std::string> command_line(const fs::path& proc) {
  std::ifstream in(proc / "cmdline", std::ios::binary);
  std::vector<std::string> argv;
  std::string arg;
  while (std::getline(in, arg, '\0')) argv.push_back(arg);
  return argv;
}

bool has_open(const fs::path& proc, const fs::path& file) {
  std::error_code ec;
  for (fs::directory_iterator it(proc / "fd", ec), end; !ec && it != end; it.increment(ec)) {
    std::error_code link_ec;
    const fs::path target = fs::read_symlink(it->path(), link_ec);
    if (!link_ec && target == file) return true;
  }
  return false;
}

// The `hilstand run` processes that have `db` open.
std::vector<pid_t> controllers_of(const fs::path& db) {
  std::vector<pid_t> pids;
  std::error_code ec;
  for (fs::directory_iterator it("/proc", ec), end; !ec && it != end; it.increment(ec)) {
    const std::string name = it->path().filename().string();
    if (name.find_first_not_of("0123456789") != std::string::npos) continue;
    const pid_t pid = static_cast<pid_t>(std::stol(name));
    if (pid == ::getpid()) continue;
    const auto argv = command_line(it->path());
    if (argv.size() < 2 || fs::path(argv[0]).filename() != "hilstand" || argv[1] != "run") continue;
    if (has_open(it->path(), db)) pids.push_back(pid);
  }
  return pids;
}

int run_stop(const std::string& db_arg, std::int64_t run) {
  if (pg::is_postgres_url(db_arg))
    throw InputError(fmt::format(
        "--db {}: a run into a lab store is stopped through its journal, on the stand that runs it: "
        "hilstand stop RUN --db JOURNAL, RUN the journal's run id (hilstand run prints the journal's path)",
        pg::url_without_password(db_arg)));
  std::error_code ec;
  const fs::path db = fs::canonical(db_arg, ec);
  if (ec) throw InputError(fmt::format("--db {}: {}", db_arg, ec.message()));
  if (run <= 0 || run > std::numeric_limits<int>::max()) throw InputError(fmt::format("RUN {}: not a run id", run));
  {
    store::ResultsReader reader(db.string());
    const auto r = reader.show_run(run);
    if (!r) throw InputError(fmt::format("run {} is not in {}", run, db.string()));
    if (r->summary.outcome != RunOutcome::kRunning) {
      fmt::print(stderr, "hilstand: run {} is not running ({}): nothing to stop\n", run, to_string(r->summary.outcome));
      return kExitFailure;
    }
  }
  const auto pids = controllers_of(db);
  if (pids.empty()) {
    fmt::print(stderr,
               "hilstand: no `hilstand run` process has {} open: run {} is not being run here (the process that "
               "ran it may have died; the next `hilstand run` on this database marks it interrupted)\n",
               db.string(), run);
    return kExitFailure;
  }
  for (pid_t pid : pids) {
    sigval value{};
    value.sival_int = static_cast<int>(run);
    if (::sigqueue(pid, stop_run_signal(), value) != 0) {
      fmt::print(stderr, "hilstand: could not signal process {}: {}\n", pid, std::strerror(errno));
      return kExitFailure;
    }
    fmt::print("asked hilstand run (process {}) to stop run {}\n", pid, run);
  }
  return kExitOk;
}

}  // namespace

int stop_run_signal() { return SIGRTMIN + 2; }

void add_stop(CLI::App& app, int& exit_code) {
  struct Args {
    std::string db = "results.db";
    std::int64_t run = 0;
  };
  auto a = std::make_shared<Args>();
  CLI::App* cmd = app.add_subcommand(
      "stop", "Stop one run of a `hilstand run` in progress (output off, relays open), leaving its other runs going");
  add_run_argument(cmd, a->run, "Run id (see hilstand runs --active)");
  cmd->add_option("--db", a->db, "The results database the run is written to (default results.db)");
  cmd->callback([a, &exit_code] { exit_code = run_stop(a->db, a->run); });
}

}  // namespace hilstand::cli
