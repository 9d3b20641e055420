// run_record (experiment.h): the resolved experiment as the store records it.

#include "experiments/experiment.h"

namespace hilstand::experiments {

records::RunRecord run_record(const Experiment& e) {
  records::RunRecord r;
  r.name = e.name;
  r.description = e.description;
  r.variation = e.variation;
  r.seed = e.seed;
  r.stand.kind = e.stand.kind == StandSpec::Kind::kSimulatedRig ? "simulated_rig" : "hardware";
  r.stand.rig_path = e.stand.rig_path;
  r.stand.channel = e.stand.channel;
  r.stand.cycler_uri = e.stand.cycler_uri;
  r.stand.relay_uri = e.stand.relay_uri;
  r.stand.load = e.stand.load == StandSpec::Load::kElectronicLoad ? "eload" : "relays";
  if (e.stand.load == StandSpec::Load::kElectronicLoad && e.stand.kind == StandSpec::Kind::kHardware) {
    r.stand.eload_uri = e.stand.eload_uri;
    r.stand.eload_min_resistance_ohm = e.stand.eload_min_resistance_ohm;
    r.stand.eload_max_resistance_ohm = e.stand.eload_max_resistance_ohm;
    r.stand.eload_watchdog_s = e.stand.eload_watchdog_s;
  }
  r.initial_soc = e.battery.initial_soc;
  for (const PackSpec& p : e.battery.packs) {
    r.packs.push_back({.battery_path = p.battery_path,
                       .q_max_c = p.params.q_max_c,
                       .R_s_ohm = p.params.R_s_ohm,
                       .q_max_override = p.overrides.q_max_c.has_value(),
                       .R_s_override = p.overrides.R_s_ohm.has_value()});
  }
  r.profile_path = e.profile_path;
  r.profile_end_s = e.profile.time_s.empty() ? 0.0 : e.profile.end_s();
  if (!e.profile.time_s.empty()) r.profile_mode = e.replay_mode == ReplayMode::kWaveform ? "waveform" : "direct";
  if (e.cycler_procedure) {
    r.profile_path = e.cycler_procedure_path;
    r.profile_mode = "procedure";
  }
  r.flight_plan_path = e.flight_plan_path;
  r.recorded_demand_path = e.recorded_demand_path;
  if (e.procedure) {
    records::RunRecordProcedure proc;
    for (const ProcedureStep& st : e.procedure->steps) {
      records::RunRecordStep step{.name = st.name, .kind = std::string(to_string(st.kind)), .until = {}};
      for (const StopCondition& c : st.until) step.until.push_back(describe(c));
      proc.steps.push_back(std::move(step));
    }
    proc.bound_s = procedure_bound_s(*e.procedure);
    r.procedure = std::move(proc);
  }
  for (const ParasiticEvent& p : e.parasitic) r.parasitic.push_back({p.at_s, p.resistance_ohm, p.until_s});
  r.safety = {.pack_min_voltage_v = e.safety.pack_min_voltage_v,
              .pack_max_voltage_v = e.safety.pack_max_voltage_v,
              .max_discharge_current_a = e.safety.max_discharge_current_a,
              .max_charge_current_a = e.safety.max_charge_current_a,
              .watchdog_s = e.safety.watchdog.count() / 1000.0,
              .on_controller_loss = e.safety.play_on_controller_loss ? "play_on" : "stop"};
  r.prognoser = e.prognoser;
  r.metadata = {.operator_name = e.metadata.operator_name,
                .pack_serials = e.metadata.pack_serials,
                .notes = e.metadata.notes,
                .extra = e.metadata.extra};
  return r;
}

}  // namespace hilstand::experiments
