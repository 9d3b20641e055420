#include "experiments/experiment.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <sstream>

#include "common/error.h"
#include "common/open_circuit.h"
#include "common/packs.h"
#include "common/table.h"
#include "demand/flight_plan.h"
#include "experiments/reader.h"
#include "model/mwf_profile.h"
#include "model/validity.h"

namespace hilstand::experiments {
namespace fs = std::filesystem;
namespace {

using detail::Reader;

std::optional<std::string> read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::ostringstream buffer;
  buffer << in.rdbuf();
  return buffer.str();
}

// The file's bytes, or InputError(path, `cannot_open`) as the loaders say it
// (and `not_a_file` for a directory or a device, when given).
std::string read_bytes(const std::string& path, std::string_view cannot_open, std::string_view not_a_file = {}) {
  std::error_code ec;
  if (!not_a_file.empty() && fs::exists(path, ec) && !fs::is_regular_file(path, ec)) {
    throw InputError(path, 0, std::string(not_a_file));
  }
  auto text = read_text(path);
  if (!text) throw InputError(path, 0, std::string(cannot_open));
  return std::move(*text);
}

std::string indent(const std::string& text) {
  std::string out = "  ";
  for (char c : text) {
    out += c;
    if (c == '\n') out += "  ";
  }
  return out;
}

std::string join_diagnostics(const std::vector<Diagnostic>& ds) {
  std::string s;
  for (const auto& d : ds) {
    if (!s.empty()) s += '\n';
    s += d.format();
  }
  return s;
}

std::chrono::milliseconds to_ms(double seconds) {
  return std::chrono::milliseconds(static_cast<std::int64_t>(std::llround(seconds * 1000.0)));
}

void read_header(Reader& rd, const toml::table& root, Experiment& e) {
  TomlReader& r = rd.toml();
  const auto* t = r.table(root, "experiment");
  if (!t) return;
  r.check_keys(*t, {"name", "description", "seed"}, "[experiment]");
  e.name = r.string(*t, "name").value_or("");
  if (r.node(*t, "name") && e.name.empty()) r.error(r.node(*t, "name"), "'name' must not be empty");
  e.description = r.string(*t, "description", false).value_or("");
  if (const auto seed = r.integer(*t, "seed")) {
    if (*seed < 0) {
      r.error(r.node(*t, "seed"), fmt::format("'seed' = {} is out of range: expected an integer >= 0", *seed));
    } else {
      e.seed = static_cast<std::uint64_t>(*seed);
    }
  }
}

void read_stand(Reader& rd, const toml::table& root, Experiment& e) {
  TomlReader& r = rd.toml();
  const auto* t = r.table(root, "stand");
  if (!t) return;
  r.check_keys(*t, {"rig", "channel", "cycler", "relays", "relay", "load", "eload_uri", "eload_min_resistance",
                    "eload_max_resistance", "eload_watchdog", "waveform_dir", "waveform_max_rows"},
               "[stand]");
  if (auto load = r.string(*t, "load", false)) {
    if (*load == "eload") {
      e.stand.load = StandSpec::Load::kElectronicLoad;
    } else if (*load != "relays") {
      r.error(r.node(*t, "load"), fmt::format("'load' = \"{}\": expected \"relays\" (the relay bank, the default) or "
                                              "\"eload\" (a programmable electronic load)",
                                              excerpt(*load)));
    }
  }
  const bool eload = e.stand.load == StandSpec::Load::kElectronicLoad;
  if (const auto rows = t->contains("waveform_max_rows") ? r.integer(*t, "waveform_max_rows") : std::nullopt) {
    if (*rows < 1 || *rows > 10'000'000) {
      r.error(r.node(*t, "waveform_max_rows"),
              fmt::format("'waveform_max_rows' = {} is out of range: expected 1..10000000 (the cycler's limit on "
                          "rows in a waveform file)",
                          *rows));
    } else {
      e.stand.waveform_max_rows = static_cast<std::size_t>(*rows);
    }
  }
  const bool has_rig = t->contains("rig");
  const bool has_hw = t->contains("cycler") || t->contains("relays") || t->contains("relay");
  if (const auto ch = r.integer(*t, "channel")) {
    if (*ch < 1 || *ch > 256) {
      r.error(r.node(*t, "channel"), fmt::format("'channel' = {} is out of range: expected 1..256", *ch));
    } else {
      e.stand.channel = static_cast<int>(*ch);
    }
  }
  if (has_rig && has_hw) {
    r.error(r.node(*t, "rig"), "give either 'rig' (a simulated rig) or 'cycler' and 'relays' (hardware), not both");
    return;
  }
  if (!has_rig && !has_hw) {
    r.error(t->source(),
            "missing the stand: 'rig' = a rig file for the simulated stand, or 'cycler' and 'relays' URIs for hardware");
    return;
  }
  if (has_rig && t->contains("waveform_dir")) {
    r.error(r.node(*t, "waveform_dir"), "'waveform_dir' is for a hardware stand: a simulated rig takes its waveforms "
                                        "over MacNet");
  }
  if (has_rig) {
    e.stand.kind = StandSpec::Kind::kSimulatedRig;
    if (auto rig = rd.file(*t, "rig", "rig file")) e.stand.rig_path = *rig;
    for (const char* key : {"eload_uri", "eload_min_resistance", "eload_max_resistance", "eload_watchdog"}) {
      if (t->contains(key)) {
        r.error(r.node(*t, key), fmt::format("'{}' is for a hardware stand: a simulated rig's electronic load is its "
                                             "rig file's [channel.eload]",
                                             key));
      }
    }
    return;
  }
  e.stand.kind = StandSpec::Kind::kHardware;
  if (t->contains("waveform_dir")) {
    if (auto dir = r.string(*t, "waveform_dir")) {
      // Relative to the experiment file, as every path in it.
      const std::filesystem::path p(*dir);
      e.stand.waveform_dir = p.is_absolute() ? *dir : (std::filesystem::path(e.path).parent_path() / p).string();
    }
  }
  auto read_uri = [&](const char* key, std::string& field, bool required) {
    if (auto uri = r.string(*t, key, required)) {
      if (uri->find("://") == std::string::npos) {
        r.error(r.node(*t, key), fmt::format("'{}' = \"{}\" is not a URI: expected e.g. \"tcp://HOST:PORT\" or "
                                             "\"serial:///dev/ttyUSB0\"",
                                             key, excerpt(*uri)));
      } else {
        field = *uri;
      }
    }
  };
  read_uri("cycler", e.stand.cycler_uri, true);
  if (eload) {
    read_uri("eload_uri", e.stand.eload_uri, true);
    const auto lo = rd.quantity(*t, "eload_min_resistance", Dimension::kResistance, true,
                                [](double v) { return v > 0; }, "a positive resistance", "ohm");
    const auto hi = rd.quantity(*t, "eload_max_resistance", Dimension::kResistance, true,
                                [](double v) { return v > 0 && std::isfinite(v); }, "a positive resistance", "ohm");
    if (lo && hi && *hi < *lo) {
      r.error(r.node(*t, "eload_max_resistance"), "'eload_max_resistance' must be at least 'eload_min_resistance'");
    }
    e.stand.eload_min_resistance_ohm = lo.value_or(0);
    e.stand.eload_max_resistance_ohm = hi.value_or(0);
    const auto wd = rd.quantity(*t, "eload_watchdog", Dimension::kTime, false, [](double v) { return v >= 0; },
                                "a time >= 0 s (0: the load has none)", "s");
    e.stand.eload_watchdog_s = wd.value_or(0);
    if (t->contains("relays") || t->contains("relay")) {
      r.error(r.node(*t, t->contains("relays") ? "relays" : "relay"),
              "with load = \"eload\" the electronic load is the parasitic load: leave out 'relays' and [[stand.relay]]");
    }
    return;
  }
  for (const char* key : {"eload_uri", "eload_min_resistance", "eload_max_resistance", "eload_watchdog"}) {
    if (t->contains(key)) r.error(r.node(*t, key), fmt::format("'{}' needs load = \"eload\"", key));
  }
  read_uri("relays", e.stand.relay_uri, true);
  // The hardware relay bank: which board channel switches which resistance
  // (a simulated rig brings its own, in the rig file).
  if (const toml::node* bank = r.node(*t, "relay")) {
    const toml::array* entries = bank->as_array();
    if (!entries || !entries->is_array_of_tables()) {
      r.error(bank, "'relay' must be a list of tables: [[stand.relay]] relay = 1, resistance = { value = 10, unit = \"ohm\" }");
      return;
    }
    for (const auto& entry : *entries) {
      const toml::table& rt = *entry.as_table();
      r.check_keys(rt, {"relay", "resistance"}, "[[stand.relay]]");
      const auto relay = r.integer(rt, "relay");
      const auto ohm = r.quantity(rt, "resistance", Dimension::kResistance);
      if (relay && (*relay < 1 || *relay > 255)) {
        r.error(r.node(rt, "relay"), fmt::format("'relay' = {} is out of range: expected a board channel 1..255", *relay));
      } else if (ohm && !(*ohm > 0)) {
        r.error(r.node(rt, "resistance"), "'resistance' must be positive");
      } else if (relay && ohm) {
        e.stand.relay_bank.push_back({static_cast<int>(*relay), *ohm});
      }
    }
  } else {
    r.error(t->source(), "a hardware stand needs its relay bank: [[stand.relay]] relay = 1, resistance = { value = 10, unit = \"ohm\" } "
                         "for each board channel");
  }
}

void read_battery(Reader& rd, const toml::table& root, Experiment& e) {
  TomlReader& r = rd.toml();
  const auto* t = r.table(root, "battery");
  if (!t) return;
  r.check_keys(*t, {"initial_soc", "pack"}, "[battery]");
  if (auto soc = rd.number(*t, "initial_soc", true, [](double v) { return v > 0 && v <= 1; }, "0 < initial_soc <= 1")) {
    e.battery.initial_soc = *soc;
  }
  const toml::node* packs = r.node(*t, "pack");
  if (!packs) {
    r.error(t->source(), "missing [[battery.pack]]: one table per pack in series (file, optional q_max and R_s)");
    return;
  }
  const toml::array* list = packs->as_array();
  if (!list || !list->is_array_of_tables()) {
    r.error(packs, "'pack' must be an array of tables: write each pack as [[battery.pack]]");
    return;
  }
  if (list->empty() || list->size() > kMaxPacksPerString) {
    r.error(packs, fmt::format("{} packs given: expected 1 to {} [[battery.pack]] (packs in series in one string; "
                               "the store records up to {} pack voltages)",
                               list->size(), kMaxPacksPerString, kMaxPacksPerString));
  }
  for (const auto& node : *list) {
    const toml::table& p = *node.as_table();
    r.check_keys(p, {"file", "q_max", "R_s"}, "[[battery.pack]]");
    PackSpec spec;
    const auto file = rd.file(p, "file", "battery parameter file");
    spec.overrides.q_max_c = rd.quantity(p, "q_max", Dimension::kCharge, false, [](double v) { return v > 0; },
                                         "a positive charge", "C");
    spec.overrides.R_s_ohm = rd.quantity(p, "R_s", Dimension::kResistance, false, [](double v) { return v > 0; },
                                         "a positive resistance", "ohm");
    if (file) {
      spec.battery_path = *file;
      try {
        const BatteryFile battery = load_battery_file(*file);
        for (const auto& [read_path, bytes] : battery.files_read) {
          add_input(e.inputs, {InputRole::kBattery, read_path, bytes});
        }
        spec.params = apply_overrides(battery.params, spec.overrides);
        for (const std::string& problem : check_params(spec.params)) {
          r.error(p.source(), fmt::format("with this pack's overrides: {}", problem));
        }
      } catch (const InputError& err) {
        r.error(r.node(p, "file"), fmt::format("battery file '{}' could not be loaded:\n{}", *file, indent(err.what())));
      }
    }
    e.battery.packs.push_back(std::move(spec));
  }
}

// Each pack's parameters, with its overrides, must be a physical battery
// (model/validity.h) at the largest current the run may draw.
void check_battery_validity(Reader& rd, const toml::table& root, const Experiment& e) {
  TomlReader& r = rd.toml();
  const auto* list = root.get_as<toml::table>("battery") ? root["battery"]["pack"].as_array() : nullptr;
  if (!list || list->size() != e.battery.packs.size()) return;
  ValidityOptions options;
  options.discharge_current_a = e.safety.max_discharge_current_a > 0 ? std::optional(e.safety.max_discharge_current_a)
                                                                       : largest_discharge_current_a(e.profile.value);
  for (std::size_t k = 0; k < list->size(); ++k) {
    const PackSpec& pack = e.battery.packs[k];
    if (pack.battery_path.empty() || !(pack.params.C_max_c > 0)) continue;  // not loaded: already reported
    const ValidityReport report = check_validity(pack.params, options);
    if (report.ok()) continue;
    const bool overridden = pack.overrides.q_max_c || pack.overrides.R_s_ohm;
    for (const ValidityProblem& problem : report.problems) {
      r.error(&(*list)[k], fmt::format("pack {} ('{}'{}, up to {:.4g} A): {}", k + 1, pack.battery_path,
                                       overridden ? " with this pack's overrides" : "", report.discharge_current_a,
                                       problem.text()));
    }
  }
}

void read_safety(Reader& rd, const toml::table& root, Experiment& e) {
  TomlReader& r = rd.toml();
  const auto* t = r.table(root, "safety");
  if (!t) return;
  r.check_keys(*t, {"pack_min_voltage", "pack_max_voltage", "max_discharge_current", "max_charge_current", "watchdog",
                    "on_controller_loss"},
               "[safety]");
  if (auto loss = r.string(*t, "on_controller_loss", false)) {
    if (*loss == "play_on") {
      e.safety.play_on_controller_loss = true;
    } else if (*loss != "stop") {
      r.error(r.node(*t, "on_controller_loss"),
              fmt::format("'on_controller_loss' = \"{}\": expected \"stop\" (the guardian suspends the cycler channel "
                          "when the controller dies; the default) or \"play_on\" (a waveform plays on to its end)",
                          excerpt(*loss)));
    }
  }
  auto positive = [](double v) { return v > 0; };
  const auto vmin = rd.quantity(*t, "pack_min_voltage", Dimension::kVoltage, true, positive, "a positive voltage", "V");
  const auto vmax = rd.quantity(*t, "pack_max_voltage", Dimension::kVoltage, true, positive, "a positive voltage", "V");
  if (vmin && vmax && *vmin >= *vmax) {
    r.error(r.node(*t, "pack_min_voltage"),
            fmt::format("'pack_min_voltage' ({} V) must be below 'pack_max_voltage' ({} V)", *vmin, *vmax));
  }
  const auto idis = rd.quantity(*t, "max_discharge_current", Dimension::kCurrent, true, positive,
                                "a positive current", "A");
  const auto ichg = rd.quantity(*t, "max_charge_current", Dimension::kCurrent, true,
                                [](double v) { return v >= 0; }, "0 or a positive current (0: no charging)", "A");
  const auto wd = rd.quantity(*t, "watchdog", Dimension::kTime, true, [](double v) { return v >= 0.2 && v <= 60; },
                              "0.2 s to 60 s (the cycler stops on its own when no command comes for this long)", "s");
  e.safety.pack_min_voltage_v = vmin.value_or(0);
  e.safety.pack_max_voltage_v = vmax.value_or(0);
  e.safety.max_discharge_current_a = idis.value_or(0);
  e.safety.max_charge_current_a = ichg.value_or(0);
  if (wd) e.safety.watchdog = to_ms(*wd);
}

void read_prognoser(Reader& rd, const toml::table& root, Experiment& e) {
  TomlReader& r = rd.toml();
  const auto* t = r.table(root, "prognoser");
  if (!t) return;
  r.check_keys(*t, {"prediction_interval", "load_bound_fraction", "detection_threshold"}, "[prognoser]");
  if (auto v = rd.quantity(*t, "prediction_interval", Dimension::kTime, true,
                           [](double x) { return x >= 0.1 && x <= 3600; }, "0.1 s (one sample) to 1 h", "s")) {
    e.prognoser.prediction_interval = to_ms(*v);
  }
  if (auto v = rd.number(*t, "load_bound_fraction", true, [](double x) { return x >= 0 && x < 1; },
                         "a fraction 0 <= f < 1 (0.3: the paper's +-30 %)")) {
    e.prognoser.load_bound_fraction = *v;
  }
  if (auto v = rd.quantity(*t, "detection_threshold", Dimension::kCurrent, true, [](double x) { return x > 0; },
                           "a positive parasitic current", "A")) {
    e.prognoser.detection_threshold_a = *v;
  }
}

void read_metadata(Reader& rd, const toml::table& root, Experiment& e) {
  TomlReader& r = rd.toml();
  const auto* t = r.table(root, "metadata", false);
  if (!t) return;
  for (auto&& [k, v] : *t) {
    const std::string key(k.str());
    if (key == "pack_serials") {
      const auto* arr = v.as_array();
      if (!arr || !std::all_of(arr->begin(), arr->end(), [](const toml::node& n) { return n.is_string(); })) {
        r.error(&v, "'pack_serials' must be an array of strings, one per pack, B1 first");
        continue;
      }
      for (const auto& n : *arr) e.metadata.pack_serials.push_back(n.as_string()->get());
    } else if (!v.is_string()) {
      r.error(&v, fmt::format("metadata '{}' must be a string (metadata is free text)", excerpt(key)));
    } else if (key == "operator") {
      e.metadata.operator_name = v.as_string()->get();
    } else if (key == "notes") {
      e.metadata.notes = v.as_string()->get();
    } else {
      e.metadata.extra[key] = v.as_string()->get();
    }
  }
}

// The profile and everything checked against it: the current limits and the parasitic schedule.
void read_profile(Reader& rd, const toml::table& root, Experiment& e, bool& profile_ok) {
  TomlReader& r = rd.toml();
  profile_ok = false;
  const auto* t = r.table(root, "profile");
  if (!t) return;
  r.check_keys(*t, {"current", "mode"}, "[profile]");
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

void read_flight_plan(Reader& rd, const toml::table& root, Experiment& e) {
  TomlReader& r = rd.toml();
  const auto* t = r.table(root, "flight_plan");
  if (!t) return;
  r.check_keys(*t, {"file", "recorded"}, "[flight_plan]");
  if (t->contains("recorded")) {
    if (t->contains("file")) {
      r.error(r.node(*t, "recorded"), "[flight_plan] takes 'file' (a flight plan) or 'recorded' (a recorded current or "
                                      "power profile), not both");
      return;
    }
    const auto recorded = rd.file(*t, "recorded", "recorded demand profile");
    if (!recorded) return;
    try {
      const std::string bytes = read_bytes(*recorded, "cannot open file for reading");
      e.recorded_demand = profile_from_table(parse_numeric_table(bytes, *recorded));
      e.recorded_demand_path = *recorded;
      add_input(e.inputs, {InputRole::kRecordedDemand, *recorded, bytes});
    } catch (const InputError& err) {
      r.error(r.node(*t, "recorded"),
              fmt::format("recorded demand '{}' could not be loaded:\n{}", *recorded, indent(err.what())));
    }
    return;
  }
  const auto path = rd.file(*t, "file", "flight plan");
  if (!path) return;
  e.flight_plan_path = *path;
  // Read as the run's prognoser reads it, so a plan that validates is one the run can use.
  try {
    const std::string bytes = read_bytes(*path, "cannot open flight-plan file for reading",
                                         "the flight-plan file path names a directory or a device, not a file");
    const FlightPlan plan = parse_flight_plan(*path, bytes);
    add_input(e.inputs, {InputRole::kFlightPlan, *path, bytes});
    if (!plan.aircraft_path.empty()) add_input(e.inputs, {InputRole::kAircraft, plan.aircraft_path, plan.aircraft_text});
  } catch (const InputError& err) {
    r.error(r.node(*t, "file"), fmt::format("flight plan '{}' could not be loaded:\n{}", *path, indent(err.what())));
  }
}

}  // namespace

Loaded<Experiment> parse_experiment(const std::string& path, std::string_view text) {
  TomlReader r(path, text);
  Loaded<Experiment> out;
  if (!r.ok()) {
    out.diagnostics = r.diagnostics();
    return out;
  }
  Reader rd(r, path);
  Experiment e;
  e.path = path;
  e.text = std::string(text);
  const toml::table& root = r.root();
  r.check_keys(root,
               {"experiment", "stand", "battery", "profile", "procedure", "flight_plan", "parasitic", "safety",
                "prognoser", "metadata"},
               "the experiment file");
  read_header(rd, root, e);
  read_stand(rd, root, e);
  read_battery(rd, root, e);
  bool profile_ok = false;
  const bool has_procedure = root.contains("procedure");
  if (has_procedure && root.contains("profile")) {
    r.error(root.get("procedure")->source(),
            "the experiment has both [profile] and [procedure]: a run replays a current profile or plays a procedure, "
            "not both (a procedure replays a profile with a step of kind = \"profile\")");
  } else if (!has_procedure) {
    read_profile(rd, root, e, profile_ok);
  }
  if (!has_procedure || root.contains("flight_plan")) read_flight_plan(rd, root, e);
  read_safety(rd, root, e);
  if (has_procedure) detail::read_procedure(rd, root, e, profile_ok);
  read_prognoser(rd, root, e);
  read_parasitic(rd, root, e, profile_ok);
  read_metadata(rd, root, e);
  if (profile_ok && !e.procedure) check_profile_limits(rd, root, e);
  check_battery_validity(rd, root, e);
  // The stand's questions (drivers/stand/validate_stand.h) are answered with the
  // stand's own code: the rig file's reader (its channel, its packs) and the
  // relay bank's (whether it can make each scheduled resistance).
  detail::check_physical(rd, root, e, profile_ok);
  out.diagnostics = r.diagnostics();
  out.diagnostics.insert(out.diagnostics.end(), rd.extra().begin(), rd.extra().end());
  if (out.diagnostics.empty()) out.value = e;
  out.partial = std::move(e);
  return out;
}

double planned_duration_s(const Experiment& e) {
  if (e.procedure) return procedure_bound_s(*e.procedure);
  return e.profile.time_s.empty() ? 0.0 : e.profile.end_s() - e.profile.start_s();
}

Loaded<Experiment> read_experiment(const std::string& path) {
  const auto text = read_text(path);
  if (!text) return {std::nullopt, {{path, 0, 0, "cannot open the experiment file for reading"}}, std::nullopt};
  return parse_experiment(path, *text);
}

namespace {

std::string number_text(double v) { return fmt::format("{}", v); }

std::string canonical_text(const std::string& path) {
  std::error_code ec;
  const auto c = fs::weakly_canonical(path, ec);
  return ec ? fs::path(path).lexically_normal().string() : c.string();
}

// [campaign] parallel, channels and rig: where and how the experiments run.
void read_scheduling(TomlReader& r, Reader& rd, const toml::table& t, Campaign& c) {
  c.parallel = r.boolean(t, "parallel", false).value_or(false);
  if (t.contains("rig")) {
    if (auto rig = rd.file(t, "rig", "rig file")) {
      c.rig_path = *rig;
      for (auto& e : c.experiments) {
        e.stand = StandSpec{};
        e.stand.kind = StandSpec::Kind::kSimulatedRig;
        e.stand.rig_path = c.rig_path;
      }
    }
  }
  if (t.contains("channels")) {
    const toml::node* n = r.node(t, "channels");
    const toml::array* list = n->as_array();
    if (!list || list->empty()) {
      r.error(n, "'channels' must be a non-empty list of channel numbers (1-based), e.g. [1, 2, 3, 4]");
      return;
    }
    for (const auto& item : *list) {
      const auto* v = item.as_integer();
      if (!v || v->get() < 1 || v->get() > 4096) {
        r.error(&item, "each entry of 'channels' must be a channel number from 1 (the rig's or the cycler's, 1-based)");
        return;
      }
      const int ch = static_cast<int>(v->get());
      if (std::find(c.channels.begin(), c.channels.end(), ch) != c.channels.end()) {
        r.error(&item, fmt::format("channel {} is listed twice in 'channels'", ch));
        return;
      }
      c.channels.push_back(ch);
    }
    for (std::size_t k = 0; k < c.experiments.size(); ++k) {
      c.experiments[k].stand.channel = c.channels[k % c.channels.size()];
    }
  } else if (c.parallel) {
    // Each on its own channel: two on one cannot run at once.
    for (std::size_t a = 0; a < c.experiments.size(); ++a) {
      for (std::size_t b = a + 1; b < c.experiments.size(); ++b) {
        const StandSpec& x = c.experiments[a].stand;
        const StandSpec& y = c.experiments[b].stand;
        const bool same_stand = x.kind == y.kind && (x.kind == StandSpec::Kind::kSimulatedRig
                                                         ? canonical_text(x.rig_path) == canonical_text(y.rig_path)
                                                         : x.cycler_uri == y.cycler_uri);
        if (same_stand && x.channel == y.channel) {
          r.error(&t, fmt::format("parallel = true: {} and {} both run on channel {} of {}; give the campaign a "
                                  "'channels' list to schedule them onto, or give them different channels",
                                  c.experiments[a].name, c.experiments[b].name, x.channel,
                                  x.kind == StandSpec::Kind::kSimulatedRig ? x.rig_path : x.cycler_uri));
          return;
        }
      }
    }
  }
}

// A campaign names experiments only: one that names itself, or another
// campaign (which could name it back), is reported with the chain of files.
bool includes_campaign(TomlReader& r, const toml::node* where, const std::string& campaign_path,
                       const std::string& file) {
  const std::string self = canonical_text(campaign_path);
  const std::string other = canonical_text(file);
  if (self == other) {
    r.error(where, fmt::format("{} includes {}: a campaign cannot list itself; name experiment files here", self,
                               other));
    return true;
  }
  TomlReader peek(file);
  if (peek.ok() && peek.root().contains("campaign")) {
    r.error(where, fmt::format("{} includes {}, which is a campaign: campaigns do not nest; name its experiment "
                               "files here instead",
                               self, other));
    return true;
  }
  return false;
}

// One run per value of the single varied setting, derived from the base experiment.
void read_variations(TomlReader& r, const toml::table& vary, const Experiment& base, Campaign& c) {
  r.check_keys(vary, {"parasitic_resistance", "parasitic_at", "parasitic_until", "initial_soc", "seed"},
               "[campaign.vary]");
  const char* lists[] = {"parasitic_resistance", "initial_soc", "seed"};
  int given = 0;
  for (const char* k : lists) given += vary.contains(k) ? 1 : 0;
  if (given != 1) {
    r.error(vary.source(), "[campaign.vary] needs exactly one of: parasitic_resistance, initial_soc, seed (a list of "
                           "values, one run each)");
    return;
  }
  auto values = [&](const char* key) -> const toml::array* {
    const toml::node* n = r.node(vary, key);
    if (!n) return nullptr;
    const toml::array* a = n->as_array();
    if (!a || a->empty()) {
      r.error(n, fmt::format("'{}' must be a non-empty list of values, one run each", key));
      return nullptr;
    }
    return a;
  };
  if (const toml::array* a = values("parasitic_resistance")) {
    const auto at = r.quantity(vary, "parasitic_at", Dimension::kTime, true);
    const auto until = r.quantity(vary, "parasitic_until", Dimension::kTime, false);
    if (at && (*at < 0 || *at >= planned_duration_s(base))) {
      r.error(r.node(vary, "parasitic_at"), fmt::format("'parasitic_at' = {} s must be within the base experiment's "
                                                        "{}, 0 to {} s",
                                                        *at, base.procedure ? "procedure" : "profile",
                                                        planned_duration_s(base)));
      return;
    }
    if (until && at && *until <= *at) {
      r.error(r.node(vary, "parasitic_until"), "'parasitic_until' must be after 'parasitic_at'");
      return;
    }
    for (const auto& n : *a) {
      Experiment e = base;
      e.parasitic.clear();
      if (n.is_string() && n.as_string()->get() == "none") {
        e.name = base.name + "-no-rp";
        e.variation = "parasitic_resistance = none";
      } else if (const toml::table* q = n.as_table()) {
        toml::table holder;
        holder.insert("v", *q);
        const auto ohm = r.quantity(holder, "v", Dimension::kResistance, true);
        if (!ohm) {
          r.error(&n, "each value must be \"none\" or { value = <number>, unit = \"ohm\" }");
          continue;
        }
        if (*ohm <= 0) {
          r.error(&n, fmt::format("resistance {} ohm is out of range: expected a positive resistance", *ohm));
          continue;
        }
        if (!at) continue;
        e.parasitic.push_back({*at, *ohm, until});
        e.name = fmt::format("{}-rp{}", base.name, number_text(*ohm));
        e.variation = fmt::format("parasitic_resistance = {} ohm at {} s", number_text(*ohm), number_text(*at));
      } else {
        r.error(&n, "each value must be \"none\" or { value = <number>, unit = \"ohm\" }");
        continue;
      }
      c.experiments.push_back(std::move(e));
    }
  } else if (const toml::array* a2 = values("initial_soc")) {
    for (const auto& n : *a2) {
      const auto v = n.value<double>();
      if (!v || !(*v > 0 && *v <= 1)) {
        r.error(&n, "each initial_soc must be a number, 0 < initial_soc <= 1");
        continue;
      }
      Experiment e = base;
      e.battery.initial_soc = *v;
      e.name = fmt::format("{}-soc{}", base.name, number_text(*v));
      e.variation = fmt::format("initial_soc = {}", number_text(*v));
      c.experiments.push_back(std::move(e));
    }
  } else if (const toml::array* a3 = values("seed")) {
    for (const auto& n : *a3) {
      const auto v = n.value_exact<std::int64_t>();
      if (!v || *v < 0) {
        r.error(&n, "each seed must be an integer >= 0");
        continue;
      }
      Experiment e = base;
      e.seed = static_cast<std::uint64_t>(*v);
      e.name = fmt::format("{}-seed{}", base.name, *v);
      e.variation = fmt::format("seed = {}", *v);
      c.experiments.push_back(std::move(e));
    }
  }
}

}  // namespace

Loaded<Campaign> read_plan(const std::string& path) {
  Loaded<Campaign> out;
  const auto text = read_text(path);
  if (!text) {
    out.diagnostics.push_back({path, 0, 0, "cannot open the file for reading"});
    return out;
  }
  TomlReader r(path, *text);
  if (!r.ok()) {
    out.diagnostics = r.diagnostics();
    return out;
  }
  const toml::table& root = r.root();
  if (!root.contains("campaign")) {
    if (!root.contains("experiment")) {
      out.diagnostics.push_back(
          {path, 1, 1, "neither an experiment ([experiment] table) nor a campaign ([campaign] table)"});
      return out;
    }
    auto e = parse_experiment(path, *text);
    out.diagnostics = std::move(e.diagnostics);
    if (!e.partial) return out;
    Campaign c;
    c.path = path;
    c.text = *text;
    c.name = e.partial->name;
    c.description = e.partial->description;
    c.single_experiment = true;
    c.experiments.push_back(std::move(*e.partial));
    if (out.diagnostics.empty()) out.value = c;
    out.partial = std::move(c);
    return out;
  }
  Reader rd(r, path);
  Campaign c;
  c.path = path;
  c.text = *text;
  r.check_keys(root, {"campaign"}, "the campaign file");
  std::vector<Diagnostic> nested;
  if (const auto* t = r.table(root, "campaign")) {
    r.check_keys(*t, {"name", "description", "experiments", "base", "vary", "parallel", "channels", "rig"},
                 "[campaign]");
    c.name = r.string(*t, "name").value_or("");
    c.description = r.string(*t, "description", false).value_or("");
    const bool listed = t->contains("experiments");
    const bool based = t->contains("base") || t->contains("vary");
    if (listed == based) {
      r.error(t->source(), "give either 'experiments' (a list of experiment files) or 'base' and [campaign.vary] "
                           "(one experiment and the values to vary)");
    } else if (listed) {
      const toml::node* n = r.node(*t, "experiments");
      const toml::array* list = n->as_array();
      if (!list || list->empty()) {
        r.error(n, "'experiments' must be a non-empty list of experiment file paths");
      } else {
        for (const auto& item : *list) {
          if (!item.is_string()) {
            r.error(&item, "each entry of 'experiments' must be a path (a string)");
            continue;
          }
          const std::string file = rd.resolve(item.as_string()->get());
          std::error_code ec;
          if (!fs::is_regular_file(file, ec)) {
            r.error(&item, fmt::format("experiment file '{}' does not exist (resolved to {})",
                                       excerpt(item.as_string()->get()), excerpt(file, 200)));
            continue;
          }
          if (includes_campaign(r, &item, path, file)) continue;
          auto e = read_experiment(file);
          nested.insert(nested.end(), e.diagnostics.begin(), e.diagnostics.end());
          if (e.partial) c.experiments.push_back(std::move(*e.partial));
        }
      }
    } else {
      const auto base_path = rd.file(*t, "base", "base experiment");
      const auto* vary = r.table(*t, "vary");
      if (base_path && !includes_campaign(r, r.node(*t, "base"), path, *base_path)) {
        auto base = read_experiment(*base_path);
        nested.insert(nested.end(), base.diagnostics.begin(), base.diagnostics.end());
        if (base.value && vary) {
          read_variations(r, *vary, *base.value, c);
        } else if (base.partial) {
          c.experiments.push_back(std::move(*base.partial));  // its stand is checked as far as it was read
        }
      }
    }
  }
  if (const auto* t = r.table(root, "campaign")) read_scheduling(r, rd, *t, c);
  out.diagnostics = r.diagnostics();
  out.diagnostics.insert(out.diagnostics.end(), nested.begin(), nested.end());
  if (out.diagnostics.empty()) out.value = c;
  out.partial = std::move(c);
  return out;
}

void schedule_on_channels(Campaign& c, const std::vector<int>& channels) {
  if (channels.empty()) throw InputError(c.path, 0, "no channels to run on");
  for (std::size_t a = 0; a < channels.size(); ++a) {
    if (channels[a] < 1) throw InputError(c.path, 0, fmt::format("channel {}: channels are numbered from 1", channels[a]));
    for (std::size_t b = a + 1; b < channels.size(); ++b) {
      if (channels[a] == channels[b]) throw InputError(c.path, 0, fmt::format("channel {} is listed twice", channels[a]));
    }
  }
  if (c.single_experiment) {
    // The one experiment on every channel at once: a campaign of it.
    const Experiment one = c.experiments.front();
    c.experiments.clear();
    for (int ch : channels) {
      Experiment e = one;
      e.stand.channel = ch;
      e.variation = fmt::format("channel {}", ch);
      c.experiments.push_back(std::move(e));
    }
    c.single_experiment = false;
    c.parallel = true;
  }
  c.channels = channels;
  for (std::size_t k = 0; k < c.experiments.size(); ++k) c.experiments[k].stand.channel = channels[k % channels.size()];
}

std::vector<int> parse_channel_list(std::string_view text, std::string_view what) {
  std::vector<int> out;
  auto bad = [&](std::string_view why) {
    return InputError(fmt::format("{} '{}': {} (e.g. 1-4 or 1,3,5-8)", what, excerpt(std::string(text)), why));
  };
  auto number = [&](std::string_view s) {
    if (s.empty() || s.size() > 4 || s.find_first_not_of("0123456789") != std::string_view::npos) {
      throw bad(fmt::format("'{}' is not a channel number", excerpt(std::string(s))));
    }
    const int v = std::stoi(std::string(s));
    if (v < 1) throw bad("channels are numbered from 1");
    return v;
  };
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t comma = std::min(text.find(',', start), text.size());
    const std::string_view part = text.substr(start, comma - start);
    const std::size_t dash = part.find('-');
    if (dash == std::string_view::npos) {
      out.push_back(number(part));
    } else {
      const int lo = number(part.substr(0, dash)), hi = number(part.substr(dash + 1));
      if (hi < lo) throw bad(fmt::format("the range {}-{} goes backwards", lo, hi));
      for (int v = lo; v <= hi; ++v) out.push_back(v);
    }
    start = comma + 1;
  }
  for (std::size_t a = 0; a < out.size(); ++a) {
    for (std::size_t b = a + 1; b < out.size(); ++b) {
      if (out[a] == out[b]) throw bad(fmt::format("channel {} is listed twice", out[a]));
    }
  }
  return out;
}

Campaign load_plan(const std::string& path) {
  auto loaded = read_plan(path);
  if (!loaded.ok()) throw InputError(join_diagnostics(loaded.diagnostics));
  return std::move(*loaded.value);
}

}  // namespace hilstand::experiments
