#pragma once
// A run, as every command that reads or stops one takes it: `RUN` or
// `--run RUN` (the spelling `fit` uses), one of the two; several runs as
// `RUN...` and `--run RUN` repeated, in any mix.

#include <CLI/CLI.hpp>

#include <cstdint>
#include <string>
#include <vector>

namespace hilstand::cli {

inline void add_run_argument(CLI::App* cmd, std::int64_t& run, const std::string& help = "Run id (see hilstand runs)") {
  CLI::Option_group* g = cmd->add_option_group("run", "The run: RUN or --run RUN");
  g->add_option("RUN", run, help);
  g->add_option("--run", run, help + "; the same as RUN");
  g->require_option(1);
}

// Runs named either way, positional first: RunList::all().
struct RunList {
  std::vector<std::int64_t> positional, named;
  std::vector<std::int64_t> all() const {
    std::vector<std::int64_t> out = positional;
    out.insert(out.end(), named.begin(), named.end());
    return out;
  }
};

inline void add_runs_argument(CLI::App* cmd, RunList& runs, const std::string& help = "Run ids (see hilstand runs)") {
  cmd->add_option("RUN", runs.positional, help);
  cmd->add_option("--run", runs.named, help + "; the same as RUN, repeatable (--run 1 --run 2)");
}

}  // namespace hilstand::cli
