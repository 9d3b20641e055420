#include "records/run_record.h"

#include <fmt/format.h>
#include <nlohmann/json.hpp>

#include <algorithm>

#include "common/error.h"

namespace hilstand::records {
namespace {

using nlohmann::json;
using nlohmann::ordered_json;

// One key of the record, read into its field: absent keeps the default and is
// noted, the wrong type throws.
class KeyReader {
 public:
  KeyReader(const json& root, RunRecord& r, const std::string& where) : root_(root), r_(r), where_(where) {}

  // The key `key` of `object`, which stands at `at` in the record ("/stand"; "" for the top).
  template <typename T>
  void get(const json& object, std::string_view at, std::string_view key, T& out) {
    const auto it = object.is_object() ? object.find(std::string(key)) : object.end();
    if (!object.is_object() || it == object.end() || it->is_null()) {
      r_.absent.push_back(fmt::format("{}/{}", at, key));
      return;
    }
    try {
      out = it->get<T>();
    } catch (const json::exception&) {
      throw InputError(where_, 0,
                       fmt::format("the run's settings (runs.settings_json) hold '{}/{}' as {}, not the {} a run "
                                   "records",
                                   at, key, it->type_name(), expected<T>()));
    }
  }
  template <typename T>
  void get(std::string_view key, T& out) {
    get(root_, "", key, out);
  }
  void absent(std::string_view pointer) { r_.absent.emplace_back(pointer); }
  const json& object(std::string_view key) const {
    static const json kNone;
    const auto it = root_.find(std::string(key));
    return it == root_.end() ? kNone : *it;
  }

 private:
  template <typename T>
  static std::string_view expected() {
    if constexpr (std::is_same_v<T, std::string>) return "text";
    if constexpr (std::is_same_v<T, bool>) return "true or false";
    if constexpr (std::is_arithmetic_v<T>) return "number";
    return "list";
  }
  const json& root_;
  RunRecord& r_;
  const std::string& where_;
};

void read_stand(KeyReader& k, const json& s, RunRecordStand& out) {
  k.get(s, "/stand", "kind", out.kind);
  k.get(s, "/stand", "rig_path", out.rig_path);
  k.get(s, "/stand", "channel", out.channel);
  k.get(s, "/stand", "cycler_uri", out.cycler_uri);
  k.get(s, "/stand", "relay_uri", out.relay_uri);
  k.get(s, "/stand", "load", out.load);
  if (s.is_object() && s.contains("eload_uri")) {
    std::string uri;
    k.get(s, "/stand", "eload_uri", uri);
    out.eload_uri = uri;
    k.get(s, "/stand", "eload_min_resistance_ohm", out.eload_min_resistance_ohm);
    k.get(s, "/stand", "eload_max_resistance_ohm", out.eload_max_resistance_ohm);
    k.get(s, "/stand", "eload_watchdog_s", out.eload_watchdog_s);
  }
}

void read_battery(KeyReader& k, const json& b, RunRecord& r) {
  k.get(b, "/battery", "initial_soc", r.initial_soc);
  if (!b.is_object() || !b.contains("packs")) {
    r.absent.emplace_back("/battery/packs");
    return;
  }
  std::size_t n = 0;
  for (const json& p : b.at("packs")) {
    const std::string at = fmt::format("/battery/packs/{}", n++);
    RunRecordPack pack;
    k.get(p, at, "battery_path", pack.battery_path);
    k.get(p, at, "q_max_c", pack.q_max_c);
    k.get(p, at, "R_s_ohm", pack.R_s_ohm);
    k.get(p, at, "q_max_override", pack.q_max_override);
    k.get(p, at, "R_s_override", pack.R_s_override);
    r.packs.push_back(std::move(pack));
  }
}

void read_procedure(KeyReader& k, const json& p, RunRecord& r) {
  if (p.is_null()) return;
  RunRecordProcedure proc;
  k.get(p, "/procedure", "bound_s", proc.bound_s);
  std::size_t n = 0;
  for (const json& s : p.value("steps", json::array())) {
    const std::string at = fmt::format("/procedure/steps/{}", n++);
    RunRecordStep step;
    k.get(s, at, "name", step.name);
    k.get(s, at, "kind", step.kind);
    k.get(s, at, "until", step.until);
    proc.steps.push_back(std::move(step));
  }
  r.procedure = std::move(proc);
}

void read_parasitic(KeyReader& k, const json& list, RunRecord& r) {
  if (list.is_null()) {
    r.absent.emplace_back("/parasitic");
    return;
  }
  std::size_t n = 0;
  for (const json& e : list) {
    const std::string at = fmt::format("/parasitic/{}", n++);
    RunRecordParasitic p;
    k.get(e, at, "at_s", p.at_s);
    k.get(e, at, "resistance_ohm", p.resistance_ohm);
    if (e.is_object() && e.contains("until_s") && !e.at("until_s").is_null()) {
      double until = 0;
      k.get(e, at, "until_s", until);
      p.until_s = until;
    }
    r.parasitic.push_back(p);
  }
}

void read_safety(KeyReader& k, const json& s, RunRecordSafety& out) {
  k.get(s, "/safety", "pack_min_voltage_v", out.pack_min_voltage_v);
  k.get(s, "/safety", "pack_max_voltage_v", out.pack_max_voltage_v);
  k.get(s, "/safety", "max_discharge_current_a", out.max_discharge_current_a);
  k.get(s, "/safety", "max_charge_current_a", out.max_charge_current_a);
  k.get(s, "/safety", "watchdog_s", out.watchdog_s);
  k.get(s, "/safety", "on_controller_loss", out.on_controller_loss);
}

void read_prognoser(KeyReader& k, const json& p, RunRecordPrognoser& out) {
  k.get(p, "/prognoser", "prediction_interval_s", out.prediction_interval_s);
  k.get(p, "/prognoser", "load_bound_fraction", out.load_bound_fraction);
  k.get(p, "/prognoser", "detection_threshold_a", out.detection_threshold_a);
  if (p.is_object() && p.contains("completion_samples")) {
    std::size_t n = 0;
    k.get(p, "/prognoser", "completion_samples", n);
    out.completion_samples = n;
  }
  if (p.is_object() && p.contains("detection_debounce_samples")) {
    int n = 0;
    k.get(p, "/prognoser", "detection_debounce_samples", n);
    out.detection_debounce_samples = n;
  }
}

void read_metadata(KeyReader& k, const json& m, RunRecordMetadata& out) {
  if (!m.is_object()) {
    k.absent("/metadata");
    return;
  }
  for (const auto& [key, value] : m.items()) {
    if (key == "operator") {
      k.get(m, "/metadata", key, out.operator_name);
    } else if (key == "pack_serials") {
      k.get(m, "/metadata", key, out.pack_serials);
    } else if (key == "notes") {
      k.get(m, "/metadata", key, out.notes);
    } else if (value.is_string()) {
      out.extra[key] = value.get<std::string>();
    }
  }
}

}  // namespace

std::string check_prediction_interval(double s) {
  if (s >= kMinPredictionIntervalS && s <= kMaxPredictionIntervalS) return {};
  return fmt::format("a prediction interval of {} s: expected {} s (one sample) to {} s (1 h)", s,
                     kMinPredictionIntervalS, kMaxPredictionIntervalS);
}

std::string to_json(const RunRecord& r) {
  ordered_json j;
  j["record_version"] = r.version;
  j["name"] = r.name;
  j["description"] = r.description;
  j["variation"] = r.variation;
  j["seed"] = r.seed;
  ordered_json stand = {{"kind", r.stand.kind},           {"rig_path", r.stand.rig_path},
                        {"channel", r.stand.channel},     {"cycler_uri", r.stand.cycler_uri},
                        {"relay_uri", r.stand.relay_uri}, {"load", r.stand.load}};
  if (r.stand.eload_uri) {
    stand["eload_uri"] = *r.stand.eload_uri;
    stand["eload_min_resistance_ohm"] = r.stand.eload_min_resistance_ohm;
    stand["eload_max_resistance_ohm"] = r.stand.eload_max_resistance_ohm;
    stand["eload_watchdog_s"] = r.stand.eload_watchdog_s;
  }
  j["stand"] = stand;
  ordered_json packs = ordered_json::array();
  for (const RunRecordPack& p : r.packs) {
    packs.push_back({{"battery_path", p.battery_path},
                     {"q_max_c", p.q_max_c},
                     {"R_s_ohm", p.R_s_ohm},
                     {"q_max_override", p.q_max_override},
                     {"R_s_override", p.R_s_override}});
  }
  j["battery"] = {{"initial_soc", r.initial_soc}, {"packs", packs}};
  j["profile_path"] = r.profile_path;
  j["profile_end_s"] = r.profile_end_s;
  if (!r.profile_mode.empty()) j["profile_mode"] = r.profile_mode;
  j["flight_plan_path"] = r.flight_plan_path;
  if (!r.recorded_demand_path.empty()) j["recorded_demand_path"] = r.recorded_demand_path;
  if (r.procedure) {
    ordered_json steps = ordered_json::array();
    for (const RunRecordStep& st : r.procedure->steps) {
      steps.push_back({{"name", st.name}, {"kind", st.kind}, {"until", st.until}});
    }
    j["procedure"] = {{"steps", steps}, {"bound_s", r.procedure->bound_s}};
  }
  ordered_json parasitic = ordered_json::array();
  for (const RunRecordParasitic& p : r.parasitic) {
    parasitic.push_back({{"at_s", p.at_s},
                         {"resistance_ohm", p.resistance_ohm},
                         {"until_s", p.until_s ? ordered_json(*p.until_s) : ordered_json(nullptr)}});
  }
  j["parasitic"] = parasitic;
  j["safety"] = {{"pack_min_voltage_v", r.safety.pack_min_voltage_v},
                 {"pack_max_voltage_v", r.safety.pack_max_voltage_v},
                 {"max_discharge_current_a", r.safety.max_discharge_current_a},
                 {"max_charge_current_a", r.safety.max_charge_current_a},
                 {"watchdog_s", r.safety.watchdog_s},
                 {"on_controller_loss", r.safety.on_controller_loss}};
  j["prognoser"] = {{"prediction_interval_s", r.prognoser.prediction_interval_s},
                    {"load_bound_fraction", r.prognoser.load_bound_fraction},
                    {"detection_threshold_a", r.prognoser.detection_threshold_a}};
  if (r.prognoser.completion_samples) j["prognoser"]["completion_samples"] = *r.prognoser.completion_samples;
  if (r.prognoser.detection_debounce_samples) {
    j["prognoser"]["detection_debounce_samples"] = *r.prognoser.detection_debounce_samples;
  }
  ordered_json meta = {{"operator", r.metadata.operator_name},
                       {"pack_serials", r.metadata.pack_serials},
                       {"notes", r.metadata.notes}};
  for (const auto& [k, v] : r.metadata.extra) meta[k] = v;
  j["metadata"] = meta;
  if (!r.prognoser_file.empty()) j["prognoser_file"] = r.prognoser_file;
  return j.dump();
}

RunRecord read_run_record(std::string_view text, const std::string& where) {
  const json j = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded() || !j.is_object()) {
    throw InputError(where, 0, "the run's settings (runs.settings_json) are not a JSON object");
  }
  RunRecord r;
  KeyReader k(j, r, where);
  r.version = j.value("record_version", 1);
  if (r.version > RunRecord::kVersion || r.version < 1) {
    throw InputError(where, 0,
                     fmt::format("the run's settings are record version {}, and this hilstand reads versions 1 to "
                                 "{}: read the database with the hilstand that wrote it, or a newer one",
                                 r.version, RunRecord::kVersion));
  }
  k.get("name", r.name);
  k.get("description", r.description);
  k.get("variation", r.variation);
  k.get("seed", r.seed);
  read_stand(k, k.object("stand"), r.stand);
  read_battery(k, k.object("battery"), r);
  k.get("profile_path", r.profile_path);
  k.get("profile_end_s", r.profile_end_s);
  if (j.contains("profile_mode")) k.get("profile_mode", r.profile_mode);
  k.get("flight_plan_path", r.flight_plan_path);
  if (j.contains("recorded_demand_path")) k.get("recorded_demand_path", r.recorded_demand_path);
  read_procedure(k, k.object("procedure"), r);
  read_parasitic(k, k.object("parasitic"), r);
  read_safety(k, k.object("safety"), r.safety);
  read_prognoser(k, k.object("prognoser"), r.prognoser);
  read_metadata(k, k.object("metadata"), r.metadata);
  if (j.contains("prognoser_file")) k.get("prognoser_file", r.prognoser_file);
  return r;
}

void require_analysis_keys(const RunRecord& r, const std::string& where) {
  std::vector<std::string> needed = {"/prognoser/prediction_interval_s", "/prognoser/load_bound_fraction",
                                     "/prognoser/detection_threshold_a", "/battery/initial_soc",
                                     "/safety/pack_min_voltage_v",       "/seed",
                                     "/flight_plan_path",                "/battery/packs"};
  for (std::size_t n = 0; n < r.packs.size(); ++n) {
    for (const char* key : {"battery_path", "q_max_c", "R_s_ohm"}) {
      needed.push_back(fmt::format("/battery/packs/{}/{}", n, key));
    }
  }
  for (const std::string& key : needed) {
    if (std::find(r.absent.begin(), r.absent.end(), key) != r.absent.end()) {
      throw InputError(where, 0,
                       fmt::format("the run's settings (runs.settings_json) have no '{}': it was not recorded by "
                                   "`hilstand run`; give it in the prognoser file",
                                   key));
    }
  }
  if (r.packs.empty()) throw InputError(where, 0, "the run's settings list no battery packs");
}

}  // namespace hilstand::records
