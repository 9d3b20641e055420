#include "inspect_waveform.h"

#include <fmt/format.h>

#include <map>
#include <tuple>

#include "commands.h"
#include "common/input_file.h"
#include "model/mwf.h"
#include "model/mwf_profile.h"

namespace hilstand::cli {
namespace {

const char* state_name(char s) { return s == 'C' ? "charge" : s == 'D' ? "discharge" : "rest"; }

std::string limit_text(char mode, double value) {
  switch (mode) {
    case 'I': return fmt::format("current at most {:g} A (I)", value);
    case 'P': return fmt::format("power at most {} W (P)", value);
    case 'R': return fmt::format("resistance at least {:g} ohm (R: current at most V / {:g})", value, value);
    case 'V': return fmt::format("voltage limit {:g} V (V, after the end condition)", value);
    default: return "none";
  }
}

void print_groups(const std::vector<mwf::WaveformRow>& rows) {
  std::map<std::tuple<char, char, double>, std::size_t> limits;
  std::map<std::tuple<char, std::string, double>, std::size_t> ends;
  std::map<std::pair<char, double>, std::size_t> reports;
  for (const auto& r : rows) {
    if (r.state != 'R' || r.limit_mode != mwf::kEmpty) ++limits[{r.state, r.limit_mode, r.limit_value}];
    ++ends[{r.state, r.end_operation, r.end_value}];
    ++reports[{r.report_mode, r.report_value}];
  }
  for (const auto& [k, n] : limits) {
    fmt::print("  limit           {} {} row{}: {}\n", n, state_name(std::get<0>(k)), n == 1 ? "" : "s",
               limit_text(std::get<1>(k), std::get<2>(k)));
  }
  for (const auto& [k, n] : ends) {
    const auto& [state, op, value] = k;
    fmt::print("  end             {} {} row{}: {}\n", n, state_name(state), n == 1 ? "" : "s",
               op.empty() ? std::string("none") : fmt::format("the waveform step ends at V {} {} V", op, value));
  }
  for (const auto& [k, n] : reports) {
    fmt::print("  report          {} row{}: {}\n", n, n == 1 ? "" : "s",
               k.first == mwf::kEmpty ? std::string("none") : fmt::format("a record every {:g} s", k.second));
  }
}

}  // namespace

int inspect_waveform(const std::string& path) {
  const mwf::ParsedWaveform w = mwf::parse_waveform(read_file_bytes(path));
  const WaveformSummary s = summarize_waveform(w.rows);
  fmt::print("{}: Maccor waveform (.MWF), {} row{} read{}\n", path, s.rows, s.rows == 1 ? "" : "s",
             w.ok() ? std::string() : fmt::format(", {} problem{} refused", w.errors.size(), w.errors.size() == 1 ? "" : "s"));
  for (const auto& e : w.errors) fmt::print("  refused: {}\n", e);
  if (w.rows.empty()) return kExitBadInput;
  fmt::print("  duration        {:.6g} s\n", s.duration_s);
  fmt::print("  rows            {} discharge, {} charge, {} rest; {} current (I), {} power (P)\n", s.discharge_rows,
             s.charge_rows, s.rest_rows, s.current_rows, s.power_rows);
  if (s.current_rows > 0) {
    fmt::print("  current         {:>12.6g} .. {:<12.6g} A (discharge positive; current rows, before limits)\n",
               s.min_current_a, s.max_current_a);
  }
  if (s.power_rows > 0) {
    fmt::print("  power           {:>12.6g} .. {:<12.6g} W (discharge positive; power rows)\n", s.min_power_w,
               s.max_power_w);
  }
  print_groups(w.rows);
  if (s.off_tick_rows > 0) {
    fmt::print("  note            {} rows end between 0.1 s ticks: direct mode holds the row in force at each "
               "tick's start\n",
               s.off_tick_rows);
  }
  if (s.power_rows > 0 || s.limited_rows > 0) {
    fmt::print("  note            direct mode converts power rows and limits to current along the experiment's "
               "modelled string; a waveform replay plays them on the cycler\n");
  }
  fmt::print("  name            {} (as hilstand names it for the tester)\n", mwf::waveform_name(format_waveform(w.rows)));
  return w.ok() ? kExitOk : kExitBadInput;
}

}  // namespace hilstand::cli
