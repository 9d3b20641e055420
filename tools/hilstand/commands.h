#pragma once
// Subcommands of build/bin/hilstand. Each registers itself on the app and, when
// run, stores its exit status in `exit_code` (see README.md for the codes).

#include <CLI/CLI.hpp>

#include <cstdint>
#include <functional>
#include <memory>
#include <string>

namespace hilstand::experiments {
struct Experiment;
}
namespace hilstand::web {
class LiveServer;
}

namespace hilstand::cli {

// Exit codes shared by every subcommand (`hilstand run` adds its own, documented there).
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailure = 1;    // the command ran and failed
inline constexpr int kExitBadInput = 2;   // bad file, argument or data; nothing was done

// hilstand-sim beside this executable (run and probe start it for a simulated rig).
std::string default_sim_path();
// hilstand-guard beside this executable (run starts one per stand it guards).
std::string default_guard_path();
// What the guardians of runs into `db` did when their controller was lost
// (drivers/guard), one line each: of run `run_id`, or of every run (0).
void print_guardian_records(const std::string& db, std::int64_t run_id);
// Said once, at the start of the next `hilstand run` into `db`: the records
// not yet reported by a run, on stderr; then marked reported.
void report_new_guardian_records(const std::string& db);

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
void add_sync(CLI::App& app, int& exit_code);  // a local results file to the lab store (cmd_sync.cc)
void add_merge(CLI::App& app, int& exit_code);  // databases into one, keyed on run UUIDs (cmd_merge.cc)

// The signal `hilstand stop` sends a `hilstand run` to stop one run: a
// real-time signal whose value is the run id (sigqueue).
int stop_run_signal();
void add_serve(CLI::App& app, int& exit_code);  // the live view of a database, read only (cmd_serve.cc)

// hilstand run --serve (cmd_serve.cc): the live view with a Stop button.
struct LiveViewArgs {
  std::string serve;       // [HOST:]PORT; empty: no live view
  std::string token_file;  // the token; empty: a random one (loopback only)
};
void add_live_view_options(CLI::App* cmd, LiveViewArgs& a);
// Throws InputError for a bad address or token, before anything is opened.
void check_live_view_args(const LiveViewArgs& a);
// Starts the live view of `db` and prints its address with the token;
// nullptr when a.serve is empty. Throws InputError for a bad address or token.
std::unique_ptr<web::LiveServer> start_live_view(const LiveViewArgs& a, const std::string& db,
                                                 std::function<bool(std::int64_t run_id)> stop_run,
                                                 std::function<void()> stop_all);
// What the progress line adds: the time left of the profile and the relay schedule now and next.
std::string progress_extras(const experiments::Experiment& e, double time_s, double total_s);

}  // namespace hilstand::cli
