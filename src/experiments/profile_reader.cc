// The [profile] and [[parasitic]] sections of an experiment file and what is
// checked against the profile: the current limits, the parasitic schedule and
// its resistance profiles (reader.h).

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <limits>
#include <sstream>

#include "common/error.h"
#include "common/open_circuit.h"
#include "common/table.h"
#include "experiments/reader.h"
#include "model/mwf_profile.h"

namespace hilstand::experiments::detail {
namespace {

// A waveform profile's currents (converted along the modelled string) against
// the current limits: the first tick over each, at the row it plays.
void check_waveform_limits(Reader& rd, const Experiment& e) {
  const SafetyLimits& s = e.safety;
  const LoadProfile& p = e.profile;
  for (const bool discharge : {true, false}) {
    for (std::size_t k = 0; k < p.value.size(); ++k) {
      const double i_a = p.value[k];
      if (discharge ? i_a <= s.max_discharge_current_a : i_a >= -s.max_charge_current_a) continue;
      std::size_t row = 0;
      for (double end_s = p.waveform[0].duration_s; row + 1 < p.waveform.size() && p.time_s[k] + 1e-9 >= end_s;) {
        end_s += p.waveform[++row].duration_s;
      }
      rd.extra().push_back(
          {e.profile_path, 0, 0,
           fmt::format("row {} ({} {} {}) asks {:.3f} A at {:.1f} s, beyond the experiment's {} of {} A ([safety] in "
                       "{}); scale the waveform or raise the limit if the packs allow it",
                       row + 1, p.waveform[row].state, p.waveform[row].control, p.waveform[row].value, i_a,
                       p.time_s[k], discharge ? "max_discharge_current" : "max_charge_current",
                       discharge ? s.max_discharge_current_a : s.max_charge_current_a, e.path)});
      break;
    }
  }
}

// A resistance profile (experiments/README.md, "Resistance profiles"): CSV
// rows `time_s,resistance_ohm`, times relative to the entry's `at`, each
// resistance held until the next row (the last until `until`, or the end of
// the run); `open` disconnects. Problems are reported at file:line.
std::vector<ParasiticEvent> read_resistance_profile(Reader& rd, const std::string& path, double at_s,
                                                    std::optional<double> until_s, double end_s,
                                                    std::vector<InputFile>& inputs) {
  std::vector<ParasiticEvent> out;
  auto problem = [&](std::int64_t line, std::string message) { rd.extra().push_back({path, line, 0, std::move(message)}); };
  const auto text = read_text(path);
  if (!text) {
    problem(0, "cannot open the resistance profile for reading");
    return out;
  }
  add_input(inputs, {InputRole::kResistanceProfile, path, *text});
  struct Row {
    double t_s;
    double r_ohm;  // kOpen: nothing connected
    std::int64_t line;
  };
  std::vector<Row> rows;
  std::istringstream in(*text);
  std::string line;
  std::int64_t number = 0;
  bool header = false;
  const std::size_t errors_before = rd.extra().size();
  while (std::getline(in, line)) {
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const auto first = line.find_first_not_of(" \t");
    if (first == std::string::npos || line[first] == '#') continue;
    const auto comma = line.find(',');
    auto field = [&](std::string f) {
      const auto a = f.find_first_not_of(" \t");
      const auto b = f.find_last_not_of(" \t");
      return a == std::string::npos ? std::string() : f.substr(a, b - a + 1);
    };
    const std::string t_text = field(line.substr(0, comma));
    const std::string r_text = comma == std::string::npos ? std::string() : field(line.substr(comma + 1));
    if (!header) {
      if (t_text != "time_s" || r_text != "resistance_ohm") {
        problem(number, fmt::format("expected the header 'time_s,resistance_ohm', found '{}'", excerpt(line)));
        return out;
      }
      header = true;
      continue;
    }
    char* end = nullptr;
    const double t = std::strtod(t_text.c_str(), &end);
    if (t_text.empty() || *end != '\0' || !std::isfinite(t) || t < 0) {
      problem(number, fmt::format("time_s '{}' is not a time >= 0 s", excerpt(t_text)));
      continue;
    }
    double ohm = kOpenCircuitOhm;
    if (r_text != "open") {
      ohm = std::strtod(r_text.c_str(), &end);
      if (r_text.empty() || *end != '\0' || !std::isfinite(ohm) || !(ohm > 0)) {
        problem(number, fmt::format("resistance_ohm '{}' is not a positive resistance (or 'open')", excerpt(r_text)));
        continue;
      }
    }
    if (!rows.empty() && !(t > rows.back().t_s)) {
      problem(number, fmt::format("time_s {} s is not after the row before ({} s, line {}): times must increase", t,
                                  rows.back().t_s, rows.back().line));
      continue;
    }
    if (at_s + t >= end_s) {
      problem(number, fmt::format("this row starts at {} s of the run ('at' {} s + {} s), after the run ends at {} s",
                                  at_s + t, at_s, t, end_s));
      continue;
    }
    if (until_s && at_s + t >= *until_s) {
      problem(number, fmt::format("this row starts at {} s of the run, at or after the entry's 'until' ({} s)",
                                  at_s + t, *until_s));
      continue;
    }
    rows.push_back({t, ohm, number});
  }
  if (!header) problem(0, "empty resistance profile: expected the header 'time_s,resistance_ohm' and rows");
  else if (rows.empty() && rd.extra().size() == errors_before) problem(number, "the resistance profile has no rows");
  if (rd.extra().size() != errors_before) return {};
  for (std::size_t i = 0; i < rows.size(); ++i) {
    if (is_open_circuit(rows[i].r_ohm)) continue;
    const std::optional<double> next = i + 1 < rows.size() ? std::optional<double>(at_s + rows[i + 1].t_s) : until_s;
    out.push_back({at_s + rows[i].t_s, rows[i].r_ohm, next});
  }
  return out;
}

}  // namespace

// The profile and everything checked against it: the current limits and the parasitic schedule.
void read_profile(Reader& rd, const toml::table& root, Experiment& e, bool& profile_ok) {
  TomlReader& r = rd.toml();
  profile_ok = false;
  const auto* t = r.table(root, "profile");
  if (!t) return;
  r.check_keys(*t, {"current", "mode", "procedure"}, "[profile]");
  if (t->contains("procedure")) {
    if (t->contains("current") || t->contains("mode")) {
      r.error(r.node(*t, "procedure"), "[profile] takes 'procedure' (a Maccor procedure the cycler runs on its own) "
                                       "or 'current' (a profile to replay, with its 'mode'), not both");
      return;
    }
    // Its length is known once it is dry-run (check_cycler_procedure).
    read_cycler_procedure(rd, *t, e);
    return;
  }
  if (auto mode = t->contains("mode") ? r.string(*t, "mode") : std::nullopt) {
    if (*mode == "waveform") {
      e.replay_mode = ReplayMode::kWaveform;
    } else if (*mode != "direct") {
      r.error(r.node(*t, "mode"), fmt::format("'mode' = \"{}\": expected \"direct\" (a set point every 100 ms over "
                                              "MacNet) or \"waveform\" (the profile played by the cycler on its clock)",
                                              excerpt(*mode)));
    }
  }
  const auto path = rd.file(*t, "current", "current profile");
  if (!path) return;
  e.profile_path = *path;
  NumericTable table;
  try {
    const std::string bytes = read_bytes(*path, "cannot open file for reading");
    if (mwf::is_waveform_path(*path)) {
      // A Maccor waveform: its rows as currents along the experiment's packs.
      if (e.battery.packs.empty()) return;  // the battery's problems are reported already
      std::vector<BatteryParams> packs;
      for (const auto& pack : e.battery.packs) packs.push_back(pack.params);
      e.profile = load_waveform_profile(*path, bytes, packs, e.battery.initial_soc).profile;
      add_input(e.inputs, {InputRole::kProfile, *path, bytes});
      profile_ok = true;
      return;
    }
    table = parse_numeric_table(bytes, *path);
    e.profile = profile_from_table(table);
    add_input(e.inputs, {InputRole::kProfile, *path, bytes});
  } catch (const InputError& err) {
    r.error(r.node(*t, "current"), fmt::format("current profile '{}' could not be loaded:\n{}", *path, indent(err.what())));
    return;
  }
  if (e.profile.kind != LoadProfile::Kind::kCurrent) {
    r.error(r.node(*t, "current"), fmt::format("'{}' is a power profile (power_w); the cycler replays current: give "
                                               "a profile with a current_a column",
                                               *path));
    return;
  }
  profile_ok = true;
}

void check_profile_limits(Reader& rd, const toml::table& root, const Experiment& e) {
  const SafetyLimits& s = e.safety;
  if (s.max_discharge_current_a <= 0) return;  // limits not read; already reported
  if (!e.profile.waveform.empty()) return check_waveform_limits(rd, e);
  const InputFile* stored = find_input(e.inputs, InputRole::kProfile, e.profile_path);
  const NumericTable table =
      stored ? parse_numeric_table(stored->content, e.profile_path) : read_numeric_table(e.profile_path);
  const std::size_t col = table.require_column("current_a");
  int over = 0, under = 0;
  for (std::size_t i = 0; i < table.rows.size(); ++i) {
    const double i_a = table.rows[i][col];
    const bool too_high = i_a > s.max_discharge_current_a;
    const bool too_low = i_a < -s.max_charge_current_a;
    if (!too_high && !too_low) continue;
    int& n = too_high ? over : under;
    if (n++ == 0) {
      rd.extra().push_back(
          {e.profile_path, table.row_lines[i], static_cast<std::int64_t>(col + 1),
           too_high ? fmt::format("current_a = {} A exceeds the experiment's max_discharge_current of {} A "
                                  "([safety] in {}); lower the profile or raise the limit if the packs allow it",
                                  i_a, s.max_discharge_current_a, e.path)
                    : fmt::format("current_a = {} A charges beyond the experiment's max_charge_current of {} A "
                                  "([safety] in {})",
                                  i_a, s.max_charge_current_a, e.path)});
    }
  }
  auto more = [&](int n, std::string_view what) {
    if (n > 1) {
      rd.extra().push_back({e.profile_path, 0, 0, fmt::format("{} more samples {} (the first is reported above)",
                                                              n - 1, what)});
    }
  };
  more(over, "exceed max_discharge_current");
  more(under, "exceed max_charge_current");
  (void)root;
}

void read_parasitic(Reader& rd, const toml::table& root, Experiment& e, bool profile_ok) {
  TomlReader& r = rd.toml();
  const toml::node* n = r.node(root, "parasitic");
  if (!n) return;  // no parasitic load: the nominal case
  const toml::array* list = n->as_array();
  if (!list || !list->is_array_of_tables()) {
    r.error(n, "'parasitic' must be an array of tables: write each event as [[parasitic]] with 'at' and 'resistance'");
    return;
  }
  struct Placed {
    ParasiticEvent event;
    const toml::table* table;
  };
  std::vector<Placed> events;
  for (const auto& node : *list) {
    const toml::table& p = *node.as_table();
    r.check_keys(p, {"at", "resistance", "profile", "until"}, "[[parasitic]]");
    const bool has_profile = p.contains("profile");
    if (has_profile && p.contains("resistance")) {
      r.error(r.node(p, "profile"), "give 'resistance' (one resistance) or 'profile' (a resistance profile file), not both");
      continue;
    }
    const auto at = rd.quantity(p, "at", Dimension::kTime, true, [](double v) { return v >= 0; }, "a time >= 0 s", "s");
    std::optional<double> res;
    if (!has_profile) {
      res = rd.quantity(p, "resistance", Dimension::kResistance, true, [](double v) { return v > 0; },
                        "a positive resistance", "ohm");
    }
    const auto until = rd.quantity(p, "until", Dimension::kTime, false, [](double v) { return v > 0; },
                                   "a time > 0 s", "s");
    if (!at || (!has_profile && !res) || (p.contains("until") && !until)) continue;
    if (until && *until <= *at) {
      r.error(r.node(p, "until"), fmt::format("'until' ({} s) must be after 'at' ({} s)", *until, *at));
      continue;
    }
    if (has_profile) {
      const auto file = rd.file(p, "profile", "resistance profile");
      if (!file) continue;
      const double end_s = profile_ok ? planned_duration_s(e) : std::numeric_limits<double>::infinity();
      for (const ParasiticEvent& ev : read_resistance_profile(rd, *file, *at, until, end_s, e.inputs)) events.push_back({ev, &p});
      continue;
    }
    if (profile_ok && *at >= planned_duration_s(e)) {
      r.error(r.node(p, "at"),
              e.procedure ? fmt::format("the parasitic load connects at {} s, after the longest the procedure can "
                                        "last ({} s): it would never be switched in",
                                        *at, planned_duration_s(e))
                          : fmt::format("the parasitic load connects at {} s, after the profile ends at {} s "
                                        "({}): it would never be switched in",
                                        *at, e.profile.end_s(), e.profile_path));
      continue;
    }
    events.push_back({{*at, *res, until}, &p});
  }
  std::stable_sort(events.begin(), events.end(),
                   [](const Placed& a, const Placed& b) { return a.event.at_s < b.event.at_s; });
  for (std::size_t i = 1; i < events.size(); ++i) {
    const ParasiticEvent& prev = events[i - 1].event;
    if (!prev.until_s || *prev.until_s > events[i].event.at_s) {
      r.error(r.node(*events[i].table, "at"),
              fmt::format("this parasitic event at {} s overlaps the one at {} s, which is still connected; give the "
                          "earlier one an 'until' at or before {} s",
                          events[i].event.at_s, prev.at_s, events[i].event.at_s));
    }
  }
  for (const auto& p : events) e.parasitic.push_back(p.event);
}

}  // namespace hilstand::experiments::detail
