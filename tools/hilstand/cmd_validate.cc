// hilstand validate: check an experiment or campaign file before anything is
// run, reporting every problem at once (file:line:column: what is expected).

#include <fmt/format.h>

#include <fstream>
#include <memory>
#include <optional>
#include <sstream>

#include "commands.h"
#include "experiments/experiment.h"
#include "maccor/procedure_check.h"
#include "stand/validate_stand.h"

namespace hilstand::cli {
namespace {

std::string describe(const experiments::Experiment& e) {
  using experiments::StandSpec;
  std::string stand = e.stand.kind == StandSpec::Kind::kSimulatedRig
                          ? fmt::format("simulated rig {} channel {}", e.stand.rig_path, e.stand.channel)
                          : fmt::format("cycler {} channel {}, relays {}", e.stand.cycler_uri, e.stand.channel,
                                        e.stand.relay_uri);
  std::string load;
  if (e.procedure) {
    load = fmt::format("procedure of {} step(s), at most {:.1f} s", e.procedure->steps.size(),
                       experiments::planned_duration_s(e));
  } else if (e.cycler_procedure) {
    load = fmt::format("Maccor procedure {} of {} step(s), run by the cycler: {:.1f} s in its dry run on the packs' "
                       "model",
                       e.cycler_procedure_path, e.cycler_procedure->steps.size(), experiments::planned_duration_s(e));
  } else {
    double peak_a = 0;
    for (double v : e.profile.value) peak_a = std::max(peak_a, v);
    load = fmt::format("profile {:.1f} s, peak {:.1f} A", experiments::planned_duration_s(e), peak_a);
  }
  std::string parasitic = "no parasitic load";
  if (!e.parasitic.empty()) {
    parasitic.clear();
    for (const auto& p : e.parasitic) {
      if (!parasitic.empty()) parasitic += ", ";
      parasitic += fmt::format("{} ohm at {} s", p.resistance_ohm, p.at_s);
      if (p.until_s) parasitic += fmt::format(" until {} s", *p.until_s);
    }
  }
  return fmt::format("{}: {}; {} pack(s) from SOC {}; {}; {}; cut-off {} V per pack{}", e.name, stand,
                     e.battery.packs.size(), e.battery.initial_soc, load, parasitic, e.safety.pack_min_voltage_v,
                     e.flight_plan_path.empty() ? "; no flight plan (estimated, not predicted)" : "");
}

struct ProcedureOptions {
  std::optional<double> max_current_a;
  std::optional<double> capacity_ah;
};

// Whether the file is a Maccor procedure (by its content: .000 is only the
// editor's habit), read far enough to tell.
bool is_procedure_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::string head(4096, '\0');
  in.read(head.data(), static_cast<std::streamsize>(head.size()));
  head.resize(static_cast<std::size_t>(in.gcount()));
  return maccor::looks_like_procedure(head);
}

// A Maccor procedure: read completely or refused, then its steps as a table
// and what the tester would refuse or what could not end.
int validate_procedure(const std::string& path, const ProcedureOptions& options) {
  const maccor::ReadProcedure read = maccor::read_procedure(path);
  if (!read.ok()) {
    for (const auto& d : read.problems) fmt::print(stderr, "{}\n", d.format());
    fmt::print(stderr, "{}: {} problem(s) reading the procedure; nothing of it was used\n", path, read.problems.size());
    return kExitBadInput;
  }
  maccor::ChannelLimits limits;
  limits.max_current_a = options.max_current_a;
  limits.capacity_ah = options.capacity_ah;
  const auto problems = maccor::check_procedure(*read.procedure, limits);
  fmt::print("{}", maccor::steps_table(*read.procedure, problems));
  if (!limits.max_current_a) fmt::print("(currents not checked against a channel's range: give --max-current A)\n");
  if (limits.max_current_a && !limits.capacity_ah) {
    fmt::print("(C-rates not checked against the range: give --capacity AH, the cell's)\n");
  }
  return problems.empty() ? kExitOk : kExitBadInput;
}

int run_validate(const std::string& path, const ProcedureOptions& options) {
  if (is_procedure_file(path)) return validate_procedure(path, options);
  // The checks `hilstand run` makes before it opens anything, and no others.
  const auto loaded = read_checked_plan(path);
  if (!loaded.ok()) {
    for (const auto& d : loaded.diagnostics) fmt::print(stderr, "{}\n", d.format());
    fmt::print(stderr, "{}: {} problem(s); fix them and validate again (nothing was run)\n", path,
               loaded.diagnostics.size());
    return kExitBadInput;
  }
  const auto& c = *loaded.value;
  auto warnings = [](const experiments::Experiment& e) {
    for (const auto& w : experiments::replay_warnings(e)) fmt::print("    warning: {}\n", w);
  };
  if (c.single_experiment) {
    fmt::print("{}: valid experiment\n  {}\n", path, describe(c.experiments.front()));
    warnings(c.experiments.front());
  } else {
    fmt::print("{}: valid campaign '{}', {} run(s) in order:\n", path, c.name, c.experiments.size());
    for (std::size_t i = 0; i < c.experiments.size(); ++i) {
      fmt::print("  {}. {}\n", i + 1, describe(c.experiments[i]));
      warnings(c.experiments[i]);
    }
  }
  return kExitOk;
}

}  // namespace

void add_validate(CLI::App& app, int& exit_code) {
  auto path = std::make_shared<std::string>();
  auto options = std::make_shared<ProcedureOptions>();
  CLI::App* cmd = app.add_subcommand(
      "validate", "Check an experiment, campaign or Maccor procedure file; exit 0 when valid, 2 if not");
  cmd->add_option("FILE", *path, "Experiment or campaign file (TOML), or a Maccor procedure (.000)")->required();
  cmd->add_option("--max-current", options->max_current_a,
                  "A procedure: the channel's current range, A (a step beyond it is a problem)")
      ->check(CLI::PositiveNumber);
  cmd->add_option("--capacity", options->capacity_ah, "A procedure: the cell's capacity, Ah, for its C-rates")
      ->check(CLI::PositiveNumber);
  cmd->callback([path, options, &exit_code] { exit_code = run_validate(*path, *options); });
}

}  // namespace hilstand::cli
