// settings_json (experiment.h): the resolved experiment as the store records it.

#include <nlohmann/json.hpp>

#include "experiments/experiment.h"

namespace hilstand::experiments {

std::string settings_json(const Experiment& e) {
  using nlohmann::ordered_json;
  ordered_json j;
  j["name"] = e.name;
  j["description"] = e.description;
  j["variation"] = e.variation;
  j["seed"] = e.seed;
  ordered_json stand;
  stand["kind"] = e.stand.kind == StandSpec::Kind::kSimulatedRig ? "simulated_rig" : "hardware";
  stand["rig_path"] = e.stand.rig_path;
  stand["channel"] = e.stand.channel;
  stand["cycler_uri"] = e.stand.cycler_uri;
  stand["relay_uri"] = e.stand.relay_uri;
  stand["load"] = e.stand.load == StandSpec::Load::kElectronicLoad ? "eload" : "relays";
  if (e.stand.load == StandSpec::Load::kElectronicLoad && e.stand.kind == StandSpec::Kind::kHardware) {
    stand["eload_uri"] = e.stand.eload_uri;
    stand["eload_min_resistance_ohm"] = e.stand.eload_min_resistance_ohm;
    stand["eload_max_resistance_ohm"] = e.stand.eload_max_resistance_ohm;
    stand["eload_watchdog_s"] = e.stand.eload_watchdog_s;
  }
  j["stand"] = stand;
  ordered_json packs = ordered_json::array();
  for (const PackSpec& p : e.battery.packs) {
    packs.push_back({{"battery_path", p.battery_path},
                     {"q_max_c", p.params.q_max_c},
                     {"R_s_ohm", p.params.R_s_ohm},
                     {"q_max_override", p.overrides.q_max_c.has_value()},
                     {"R_s_override", p.overrides.R_s_ohm.has_value()}});
  }
  j["battery"] = {{"initial_soc", e.battery.initial_soc}, {"packs", packs}};
  j["profile_path"] = e.profile_path;
  j["profile_end_s"] = e.profile.time_s.empty() ? 0.0 : e.profile.end_s();
  if (!e.profile.time_s.empty()) j["profile_mode"] = e.replay_mode == ReplayMode::kWaveform ? "waveform" : "direct";
  j["flight_plan_path"] = e.flight_plan_path;
  if (!e.recorded_demand_path.empty()) j["recorded_demand_path"] = e.recorded_demand_path;
  if (e.procedure) {
    ordered_json steps = ordered_json::array();
    for (const ProcedureStep& st : e.procedure->steps) {
      ordered_json until = ordered_json::array();
      for (const StopCondition& c : st.until) until.push_back(describe(c));
      steps.push_back({{"name", st.name}, {"kind", to_string(st.kind)}, {"until", until}});
    }
    j["procedure"] = {{"steps", steps}, {"bound_s", procedure_bound_s(*e.procedure)}};
  }
  ordered_json parasitic = ordered_json::array();
  for (const ParasiticEvent& p : e.parasitic) {
    ordered_json ev = {{"at_s", p.at_s}, {"resistance_ohm", p.resistance_ohm}};
    ev["until_s"] = p.until_s ? ordered_json(*p.until_s) : ordered_json(nullptr);
    parasitic.push_back(ev);
  }
  j["parasitic"] = parasitic;
  j["safety"] = {{"pack_min_voltage_v", e.safety.pack_min_voltage_v},
                 {"pack_max_voltage_v", e.safety.pack_max_voltage_v},
                 {"max_discharge_current_a", e.safety.max_discharge_current_a},
                 {"max_charge_current_a", e.safety.max_charge_current_a},
                 {"watchdog_s", e.safety.watchdog.count() / 1000.0},
                 {"on_controller_loss", e.safety.play_on_controller_loss ? "play_on" : "stop"}};
  j["prognoser"] = {{"prediction_interval_s", e.prognoser.prediction_interval.count() / 1000.0},
                    {"load_bound_fraction", e.prognoser.load_bound_fraction},
                    {"detection_threshold_a", e.prognoser.detection_threshold_a}};
  ordered_json meta = {{"operator", e.metadata.operator_name},
                       {"pack_serials", e.metadata.pack_serials},
                       {"notes", e.metadata.notes}};
  for (const auto& [k, v] : e.metadata.extra) meta[k] = v;
  j["metadata"] = meta;
  return j.dump();
}

}  // namespace hilstand::experiments
