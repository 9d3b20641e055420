#pragma once
// Subcommands of build/bin/hilstand. Each registers itself on the app and, when
// run, stores its exit status in `exit_code` (see README.md for the codes).

#include <CLI/CLI.hpp>

#include <string>

namespace hilstand::cli {

// Exit codes shared by every subcommand (`hilstand run` adds its own, documented there).
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;    // the command ran and failed
inline constexpr int kExitBadInput = 2;   // bad file, argument or data; nothing was done

// hilstand-sim beside this executable (run and probe start it for a simulated rig).
std::string default_sim_path();

void add_simulate(CLI::App& app, int& exit_code);
void add_report(CLI::App& app, int& exit_code);  // report and metrics
void add_validate(CLI::App& app, int& exit_code);
void add_runs(CLI::App& app, int& exit_code);
void add_show(CLI::App& app, int& exit_code);
void add_export(CLI::App& app, int& exit_code);
void add_query(CLI::App& app, int& exit_code);
void add_estimate(CLI::App& app, int& exit_code);
void add_inspect(CLI::App& app, int& exit_code);  // recorded data, as estimate and prognose read it
void add_profile(CLI::App& app, int& exit_code);
void add_prognose(CLI::App& app, int& exit_code);
void add_probe(CLI::App& app, int& exit_code);
void add_run(CLI::App& app, int& exit_code);
void add_reprocess(CLI::App& app, int& exit_code);
void add_fit(CLI::App& app, int& exit_code);  // parameter identification (src/fit)
void add_stop(CLI::App& app, int& exit_code);  // one run of a hilstand run in progress

// The signal `hilstand stop` sends a `hilstand run` to stop one run: a
// real-time signal whose value is the run id (sigqueue).
int stop_run_signal();

}  // namespace hilstand::cli
