#pragma once
// A simulated bench run for the diagnoser: a string of packs replaying a
// current profile (the cycler's i_m), a parasitic resistance switched across
// the string at a given time, and seeded white Gaussian noise on every
// measured signal. The true physics is BatteryString's, as on the simulated rig.

#include <cstdint>
#include <limits>
#include <vector>

#include "model/battery_model.h"
#include "model/load_profile.h"

namespace hilstand {

// One parasitic resistance across the string from at_s until until_s.
struct ParasiticStep {
  double at_s = 0;
  double until_s = std::numeric_limits<double>::infinity();
  double R_p_ohm = 0;
};

struct NoisyRunSettings {
  double R_p_ohm = 0;                 // 0 or infinity: no parasitic load
  double switch_time_s = 200;         // R_p is across the string from this time on
  // Loads that come and go; when not empty, used instead of R_p_ohm and
  // switch_time_s. They must not overlap.
  std::vector<ParasiticStep> steps;
  double current_sigma_a = 0.05;      // on i* and on i_m*, independently
  double pack_voltage_sigma_v = 0.005;  // on each pack's voltage; the string's is their sum
  std::uint64_t seed = 1;
  double soc0 = 1.0;
  double cutoff_v = 17.0;             // the run ends when a pack's true voltage reaches it (0: never)
};

struct NoisyRunSample {
  double time_s = 0;
  double battery_current_a = 0;   // i*, measured
  double motor_current_a = 0;     // i_m*, measured
  double voltage_v = 0;           // V_b* across the string, measured
  std::vector<double> pack_voltage_v;  // measured
  double true_parasitic_current_a = 0;
};

// One sample per profile sample (held over the step); the measurements of a
// sample are taken at its start, where the step's current is set.
std::vector<NoisyRunSample> simulate_noisy_run(const LoadProfile& current_profile, const std::vector<BatteryParams>& packs,
                                               const NoisyRunSettings& settings);

}  // namespace hilstand
