// hilstand serve: the live view of a results database in the browser, read
// only (follows every run still being written), and the --serve of `hilstand
// run` (start_live_view), which adds the Stop button. See drivers/web/README.md.

#include <pthread.h>
#include <signal.h>

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <fstream>
#include <sstream>

#include "commands.h"
#include "common/error.h"
#include "experiments/experiment.h"
#include "pg/pg_connection.h"
#include "web/listen_address.h"
#include "web/server.h"

namespace hilstand::cli {
namespace {

struct ServeArgs {
  std::string db = "results.db";
  std::string listen = "127.0.0.1:0";
  std::string token_file;
};

// The token in `path`: its first line, without surrounding white space.
std::string read_token_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw InputError(path, 0, "cannot read the token file");
  std::string line;
  std::getline(in, line);
  while (!line.empty() && std::isspace(static_cast<unsigned char>(line.back()))) line.pop_back();
  std::size_t start = 0;
  while (start < line.size() && std::isspace(static_cast<unsigned char>(line[start]))) ++start;
  line.erase(0, start);
  if (line.size() < 16) {
    throw InputError(path, 1, "the token must be at least 16 characters (a random one: `openssl rand -hex 16 > FILE`)");
  }
  return line;
}

web::ServerOptions server_options(const std::string& listen, const std::string& token_file, const std::string& db,
                                  const std::string& served_by) {
  std::string error;
  const auto address = web::parse_listen_address(listen, error);
  if (!address) throw InputError(fmt::format("--serve/--listen {}", error));
  web::ServerOptions o;
  o.db_path = db;
  o.listen = *address;
  o.served_by = served_by;
  if (!token_file.empty()) o.token = read_token_file(token_file);
  if (!address->loopback() && o.token.empty()) {
    throw InputError(fmt::format(
        "--serve/--listen {}: {} is not a loopback address, so the live view needs a token given with "
        "--token-file FILE (at least 16 characters; every request must then present it): anyone who can reach the "
        "port could otherwise read the runs, and the page can stop a stand",
        listen, address->host));
  }
  o.log = [](const std::string& line) { fmt::print(stderr, "hilstand: {}\n", line); };
  return o;
}

std::unique_ptr<web::LiveServer> start(web::ServerOptions o) {
  try {
    return std::make_unique<web::LiveServer>(std::move(o));
  } catch (const web::ServerError& e) {
    throw InputError(e.what());
  }
}

int run_serve(const ServeArgs& a) {
  // Blocked before the server's thread starts, so it inherits the mask and
  // the signals come to sigwait below.
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
  auto server = start(server_options(a.listen, a.token_file, a.db, "hilstand serve"));
  fmt::print(stderr,
             "hilstand serve: the live view of {} (read only: it cannot stop runs) at\n  {}\nCtrl-C to stop serving.\n",
             a.db, server->url());
  int sig = 0;
  sigwait(&set, &sig);
  fmt::print(stderr, "hilstand serve: stopped\n");
  return kExitOk;
}

}  // namespace

void check_live_view_args(const LiveViewArgs& a) {
  if (!a.serve.empty()) (void)server_options(a.serve, a.token_file, "", "hilstand run");
}

std::unique_ptr<web::LiveServer> start_live_view(const LiveViewArgs& a, const std::string& db,
                                                 std::function<bool(std::int64_t)> stop_run,
                                                 std::function<void()> stop_all) {
  if (a.serve.empty()) return nullptr;
  web::ServerOptions o = server_options(a.serve, a.token_file, db, "hilstand run");
  o.stop_run = [stop_run = std::move(stop_run)](std::int64_t run_id) {
    if (!stop_run(run_id)) return false;
    fmt::print(stderr, "\nhilstand: stop of run {} requested from the live view; stopping the stand safely\n", run_id);
    return true;
  };
  o.stop_all = [stop_all = std::move(stop_all)] {
    stop_all();
    fmt::print(stderr, "\nhilstand: stop of every run requested from the live view; stopping the stands safely\n");
  };
  auto server = start(std::move(o));
  fmt::print(stderr, "hilstand: live view at {}\n  (the token in this address is what the Stop button needs)\n",
             server->url());
  return server;
}

void add_live_view_options(CLI::App* cmd, LiveViewArgs& a) {
  cmd->add_option("--serve", a.serve,
                  "Serve the live view in the browser on [HOST:]PORT (default host 127.0.0.1; port 0: any free one); "
                  "the address to open, with its token, is printed");
  cmd->add_option("--token-file", a.token_file,
                  "The live view's token, from this file's first line (at least 16 characters); needed to serve on a "
                  "non-loopback address, where every request must then present it. Default: a random one")
      ->check(CLI::ExistingFile);
}

std::string progress_extras(const experiments::Experiment& e, double time_s, double total_s) {
  std::string out = fmt::format("{:.0f} s left", std::max(0.0, total_s - time_s));
  // The relay schedule as the runner follows it: what is across the string now, and the next switch.
  const experiments::ParasiticEvent* now = nullptr;
  const experiments::ParasiticEvent* next = nullptr;
  for (const auto& p : e.parasitic) {
    if (p.at_s <= time_s && (!p.until_s || time_s < *p.until_s)) now = &p;
    if (p.at_s > time_s && !next) next = &p;
  }
  if (now) {
    out += fmt::format("  R_p {:g} ohm since {:.0f} s", now->resistance_ohm, now->at_s);
    if (now->until_s) out += fmt::format(", open at {:.0f} s", *now->until_s);
  } else if (next) {
    out += fmt::format("  relay open, {:g} ohm at {:.0f} s", next->resistance_ohm, next->at_s);
  } else if (!e.parasitic.empty()) {
    out += "  relay open";
  }
  return out;
}

void add_serve(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<ServeArgs>();
  CLI::App* cmd = app.add_subcommand(
      "serve", "Serve the live view of a results database in the browser (read only; follows runs being written)");
  cmd->add_option("--db", args->db, "Results database (default: results.db)")
      ->check(CLI::Validator(
          [](std::string& db) -> std::string {
            if (pg::is_postgres_url(db))
              return fmt::format("{}: the live view follows an SQLite file; for a run into a lab store, serve its "
                                 "journal on the stand (hilstand run prints the journal's path)",
                                 pg::url_without_password(db));
            return CLI::ExistingFile(db);
          },
          "FILE"));
  cmd->add_option("--listen", args->listen,
                  "[HOST:]PORT to serve on (default 127.0.0.1:0, any free port; a non-loopback host needs "
                  "--token-file)");
  cmd->add_option("--token-file", args->token_file,
                  "A token from this file's first line (at least 16 characters), which every request must then "
                  "present; needed for a non-loopback host")
      ->check(CLI::ExistingFile);
  cmd->footer(
      "The page lists every run of the database and draws the figures of the one chosen, growing while the run is "
      "written. It cannot stop runs: the Stop button is on the page of `hilstand run --serve`.");
  cmd->callback([args, &exit_code] { exit_code = run_serve(*args); });
}

}  // namespace hilstand::cli
