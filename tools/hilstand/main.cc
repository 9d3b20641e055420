// build/bin/hilstand: the lab engineer's command line. Thin: parse, call the
// core library, print. Errors in input files end with exit code 2 and a message
// that names the file, line and key.

#include <fmt/format.h>

#include <exception>

#include "commands.h"
#include "common/error.h"
#include "common/version.h"

int main(int argc, char** argv) {
  CLI::App app{"hilstand: hardware-in-the-loop test-stand controller for battery experiments"};
  app.set_version_flag("--version", std::string(hilstand::kVersion));
  app.require_subcommand(1);
  int exit_code = hilstand::cli::kExitOk;
  hilstand::cli::add_simulate(app, exit_code);
  hilstand::cli::add_report(app, exit_code);
  hilstand::cli::add_validate(app, exit_code);
  hilstand::cli::add_runs(app, exit_code);
  hilstand::cli::add_show(app, exit_code);
  hilstand::cli::add_export(app, exit_code);
  hilstand::cli::add_query(app, exit_code);
  hilstand::cli::add_estimate(app, exit_code);
  hilstand::cli::add_inspect(app, exit_code);
  hilstand::cli::add_profile(app, exit_code);
  hilstand::cli::add_prognose(app, exit_code);
  hilstand::cli::add_probe(app, exit_code);
  hilstand::cli::add_run(app, exit_code);
  hilstand::cli::add_reprocess(app, exit_code);
  hilstand::cli::add_fit(app, exit_code);
  hilstand::cli::add_stop(app, exit_code);
  hilstand::cli::add_sync(app, exit_code);
  hilstand::cli::add_merge(app, exit_code);
  hilstand::cli::add_serve(app, exit_code);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // CLI11 prints the help or version (its code 0) or the problem; its own
    // codes for a bad command line (105, 106, 109, ...) become ours.
    return app.exit(e) == 0 ? hilstand::cli::kExitOk : hilstand::cli::kExitBadInput;
  } catch (const hilstand::InputError& e) {
    fmt::print(stderr, "hilstand: {}\n", e.what());
    return hilstand::cli::kExitBadInput;
  } catch (const std::exception& e) {
    fmt::print(stderr, "hilstand: error: {}\n", e.what());
    return hilstand::cli::kExitFailure;
  }
  return exit_code;
}
