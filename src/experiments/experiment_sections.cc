// The experiment file's sections other than [profile] and [[parasitic]]:
// [experiment], [stand], [battery], [flight_plan], [safety], [prognoser],
// [metadata], and the packs' validity at the run's currents (reader.h).

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <filesystem>

#include "common/error.h"
#include "common/packs.h"
#include "demand/flight_plan.h"
#include "experiments/reader.h"
#include "model/validity.h"

namespace hilstand::experiments::detail {
namespace {

std::chrono::milliseconds to_ms(double seconds) {
  return std::chrono::milliseconds(static_cast<std::int64_t>(std::llround(seconds * 1000.0)));
}

// A hardware stand's [stand] keys: the cycler, and the parasitic load (the
// relay bank or the electronic load) with its URIs.
void read_hardware_stand(Reader& rd, const toml::table& stand, Experiment& e) {
  TomlReader& r = rd.toml();
  const toml::table* t = &stand;
  const bool eload = e.stand.load == StandSpec::Load::kElectronicLoad;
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

}  // namespace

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
  read_hardware_stand(rd, *t, e);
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
  r.check_keys(*t, {"prediction_interval", "load_bound_fraction", "detection_threshold", "completion_samples"},
               "[prognoser]");
  if (auto v = rd.quantity(*t, "prediction_interval", Dimension::kTime, true,
                           [](double x) { return records::check_prediction_interval(x).empty(); },
                           "0.1 s (one sample) to 1 h", "s")) {
    e.prognoser.prediction_interval_s = *v;
  }
  if (auto v = rd.number(*t, "load_bound_fraction", true, [](double x) { return x >= 0 && x < 1; },
                         "a fraction 0 <= f < 1 (0.3: the paper's +-30 %)")) {
    e.prognoser.load_bound_fraction = *v;
  }
  if (auto v = rd.quantity(*t, "detection_threshold", Dimension::kCurrent, true, [](double x) { return x > 0; },
                           "a positive parasitic current", "A")) {
    e.prognoser.detection_threshold_a = *v;
  }
  if (auto v = r.integer(*t, "completion_samples", false)) {
    if (*v >= 0 && static_cast<std::size_t>(*v) <= records::kMaxCompletionSamples) {
      e.prognoser.completion_samples = static_cast<std::size_t>(*v);
    } else {
      r.error(r.node(*t, "completion_samples"), "completion_samples: expected 0 (no probability) to 1000000");
    }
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

}  // namespace hilstand::experiments::detail
