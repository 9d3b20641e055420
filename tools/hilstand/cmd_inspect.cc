// hilstand inspect: what the recorded-data reader makes of a file, before it
// is given to estimate, prognose or simulate: the format, the column, unit
// and sign taken for each quantity, and each quantity's range.

#include <fmt/format.h>

#include <algorithm>
#include <memory>
#include <vector>

#include "commands.h"
#include "data_args.h"
#include "data_check.h"
#include "inspect_waveform.h"
#include "model/battery_file.h"
#include "model/mwf.h"

namespace hilstand::cli {
namespace {

struct InspectArgs {
  std::string path;
  DataArgs data;
  std::string battery_path;  // --battery: the data checked against it (data_check.h)
};

void range(const char* what, const std::vector<double>& v, const char* unit) {
  if (v.empty()) return;
  const auto [lo, hi] = std::minmax_element(v.begin(), v.end());
  fmt::print("  {:<15} {:>12.6g} .. {:<12.6g} {}\n", what, *lo, *hi, unit);
}

int run_inspect(const InspectArgs& a) {
  if (mwf::is_waveform_path(a.path)) return inspect_waveform(a.path);
  DataArgs quiet = a.data;
  quiet.quiet = true;
  const data::Recording r = read_data(a.path, quiet);
  fmt::print("{}: {}, {} rows from line {} to {}\n", a.path, r.format, r.size(), r.lines.front(), r.lines.back());
  for (const auto& n : r.notes) fmt::print("  {}\n", n);
  std::vector<double> steps;
  for (std::size_t k = 1; k < r.size(); ++k) {
    if (r.time_s[k] > r.time_s[k - 1]) steps.push_back(r.time_s[k] - r.time_s[k - 1]);  // a repeated time is no step
  }
  std::string step = "one row";
  if (!steps.empty()) {
    std::nth_element(steps.begin(), steps.begin() + static_cast<long>(steps.size() / 2), steps.end());
    step = fmt::format("median step {:.6g} s", steps[steps.size() / 2]);
  }
  fmt::print("  time            {:>12.6g} .. {:<12.6g} s ({:.6g} s, {})\n", r.time_s.front(), r.time_s.back(),
             r.time_s.back() - r.time_s.front(), step);
  fmt::print("  repeated times  {} (rows at the time of the row before, kept as instantaneous changes)\n",
             r.repeated_times);
  range("current", r.current_a, "A (discharge positive)");
  range("motor current", r.motor_current_a, "A");
  range("voltage", r.voltage_v, "V");
  range("power", r.power_w, "W (discharge positive)");
  for (std::size_t k = 0; k < r.pack_voltage_v.size(); ++k) {
    range(fmt::format("pack {} voltage", k + 1).c_str(), r.pack_voltage_v[k], "V");
  }
  if (!a.battery_path.empty()) {
    check_data(r, load_battery_file(a.battery_path), datacheck::Use::kPackVoltages, a.data);
    if (!a.data.unchecked) fmt::print("  fits the pack of {}\n", a.battery_path);
  }
  return kExitOk;
}

}  // namespace

void add_inspect(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<InspectArgs>();
  CLI::App* cmd = app.add_subcommand(
      "inspect", "Show what hilstand reads from a recorded-data file (format, columns, units, sign, ranges)");
  cmd->add_option("FILE", args->path, "Recorded data: hilstand's, or a Maccor, Arbin, Neware, BioLogic (.mpt), PEC, Battery Archive, Battery "
                  "Data Format or NASA playback export; or a Maccor waveform (.mwf)")
      ->required()
      ->check(CLI::ExistingFile);
  add_data_options(cmd, args->data);
  cmd->add_option("--battery", args->battery_path,
                  "Check the data against this battery file as estimate, prognose, fit and simulate do (exit 2 when "
                  "they do not fit)")
      ->check(CLI::ExistingFile);
  cmd->callback([args, &exit_code] { exit_code = run_inspect(*args); });
}

}  // namespace hilstand::cli
