// [profile] procedure: a Maccor procedure (the lab's .000 file) the cycler
// runs on its own (reader.h). Read and checked as the tester would check it,
// then dry-run on the battery model of the experiment's packs, before
// anything is energised: the dry run gives the run its expected length and
// shows the currents the procedure draws against the [safety] limits.

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <memory>

#include "common/error.h"
#include "experiments/reader.h"
#include "maccor/execution.h"
#include "maccor/procedure_check.h"
#include "experiments/string_cell.h"

namespace hilstand::experiments {

double procedure_capacity_ah(const Experiment& e) {
  double smallest = 0;
  for (const PackSpec& p : e.battery.packs) {
    const double ah = p.params.C_max_c / 3600.0;
    if (smallest == 0 || ah < smallest) smallest = ah;
  }
  return smallest;
}

namespace detail {
namespace {

// The tester finds a procedure by its file name without .000.
constexpr std::size_t kMaxProcedureNameChars = 24;

}  // namespace

void read_cycler_procedure(Reader& rd, const toml::table& profile, Experiment& e) {
  TomlReader& r = rd.toml();
  const auto path = rd.file(profile, "procedure", "Maccor procedure");
  if (!path) return;
  std::string bytes;
  try {
    bytes = read_bytes(*path, "cannot open file for reading");
  } catch (const InputError& err) {
    r.error(r.node(profile, "procedure"), fmt::format("Maccor procedure '{}': {}", *path, err.what()));
    return;
  }
  maccor::ReadProcedure read = maccor::parse_procedure(*path, bytes);
  if (!read.ok()) {
    for (Diagnostic& d : read.problems) rd.extra().push_back(std::move(d));
    return;
  }
  const std::string name = std::filesystem::path(*path).stem().string();
  if (name.empty() || name.size() > kMaxProcedureNameChars) {
    r.error(r.node(profile, "procedure"),
            fmt::format("'{}': the tester names a procedure by its file name without .000, 1 to {} characters; "
                        "rename the file",
                        *path, kMaxProcedureNameChars));
    return;
  }
  e.cycler_procedure_path = *path;
  e.cycler_procedure = std::make_shared<const maccor::ProcedureFile>(std::move(*read.procedure));
  add_input(e.inputs, {InputRole::kProfile, *path, std::move(bytes)});
}

void check_cycler_procedure(Reader& rd, const toml::table& root, Experiment& e, bool& profile_ok) {
  if (!e.cycler_procedure) return;
  TomlReader& r = rd.toml();
  const maccor::ProcedureFile& p = *e.cycler_procedure;
  const std::string& file = e.cycler_procedure_path;
  // Not read (reported where they were): nothing to check the procedure against.
  if (e.battery.packs.empty() || e.safety.max_discharge_current_a <= 0) return;
  const double capacity_ah = procedure_capacity_ah(e);
  const std::size_t before = rd.extra().size();
  // What the tester would refuse, or what could never end, with the
  // experiment's discharge limit as the channel's range.
  for (const maccor::ProcedureProblem& problem :
       maccor::check_procedure(p, {.max_current_a = e.safety.max_discharge_current_a, .capacity_ah = capacity_ah})) {
    std::string message = problem.message;
    if (problem.kind == maccor::ProblemKind::kCurrentBeyondRange) {
      message += fmt::format(" (the range here is the experiment's [safety] max_discharge_current, {} A)",
                             e.safety.max_discharge_current_a);
    }
    rd.extra().push_back({file, problem.line, 0, std::move(message)});
  }
  maccor::ExecutionOptions options;
  options.capacity_ah = capacity_ah;
  for (const std::string& why : maccor::unsupported(p, options)) {
    rd.extra().push_back({file, 0, 0,
                          fmt::format("{}: hilstand dry-runs a procedure on the battery model before it runs it on a "
                                      "cycler (to know its length and the currents it draws), and cannot dry-run this",
                                      why)});
  }
  if (rd.extra().size() > before) return;

  std::vector<BatteryParams> packs;
  for (const PackSpec& pack : e.battery.packs) packs.push_back(pack.params);
  StringCell cell(BatteryString(packs, e.battery.initial_soc));
  maccor::Execution dry;
  try {
    dry = maccor::execute(p, cell, options);
  } catch (const std::exception& ex) {
    rd.extra().push_back({file, 0, 0, fmt::format("the dry run on the packs' battery model failed: {}", ex.what())});
    return;
  }
  const auto* t = r.table(root, "profile", false);
  const toml::node* at = t ? r.node(*t, "procedure") : nullptr;
  if (!dry.reached_end) {
    r.error(at, fmt::format("procedure '{}' does not reach its End on the battery model of the packs ({}); try it "
                            "with `hilstand simulate --procedure {}` and check its end entries",
                            file, dry.stopped, file));
    return;
  }
  if (cell.largest_discharge_a() > e.safety.max_discharge_current_a * (1 + 1e-9)) {
    r.error(at, fmt::format("procedure '{}' draws {:.4g} A at {:.1f} s of its dry run, beyond the experiment's "
                            "max_discharge_current of {} A ([safety]); lower the step or raise the limit if the packs "
                            "allow it",
                            file, cell.largest_discharge_a(), cell.largest_discharge_at_s(), e.safety.max_discharge_current_a));
  }
  if (cell.largest_charge_a() > e.safety.max_charge_current_a * (1 + 1e-9) + 1e-9) {
    r.error(at, fmt::format("procedure '{}' charges at {:.4g} A at {:.1f} s of its dry run, beyond the experiment's "
                            "max_charge_current of {} A ([safety])",
                            file, cell.largest_charge_a(), cell.largest_charge_at_s(), e.safety.max_charge_current_a));
  }
  e.cycler_procedure_expected_s = dry.duration_s;
  profile_ok = true;
}

}  // namespace detail
}  // namespace hilstand::experiments
