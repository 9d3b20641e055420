#pragma once
// A cycler current profile from a plan's power demand: the string of packs is
// simulated along the plan and the current at each step is i = P / V_string,
// with V_string the modelled string voltage at the start of the step
// (src/demand/README.md, "Current from power").

#include <ostream>
#include <vector>

#include "demand/power_demand.h"
#include "model/battery_model.h"
#include "model/load_profile.h"

namespace hilstand {

struct CurrentProfileOptions {
  double soc0 = 1.0;
  DemandCase demand_case = DemandCase::kMedian;
  Integrator integrator = Integrator::kEuler;
};

struct CurrentProfile {
  LoadProfile profile;            // kind kCurrent, one sample per demand sample (t = 0 .. end)
  double min_pack_voltage_v = 0;  // lowest pack voltage met along the way
  double final_min_soc = 0;       // lowest pack SOC at the end of the plan
  double charge_ah = 0;           // charge drawn over the plan
};

// `packs` are in series (the paper's B1 and B2: two packs of one parameter file).
CurrentProfile derive_current_profile(const PowerDemand& demand, const std::vector<BatteryParams>& packs,
                                      const CurrentProfileOptions& options = {});

// CSV `time_s,current_a`, times to 0.1 ms and currents to 0.1 mA: the shipped
// profiles are reviewed as text, and finer digits would only be model noise.
void write_current_profile_csv(std::ostream& out, const LoadProfile& profile);

}  // namespace hilstand
