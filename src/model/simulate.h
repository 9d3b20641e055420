#pragma once
// Open-loop simulation of one battery along a load profile.

#include <optional>
#include <vector>

#include "model/battery_model.h"
#include "model/load_profile.h"

namespace hilstand {

struct SimulationSample {
  double time_s;
  double current_a;
  double voltage_v;
  double soc;
};

struct SimulationOptions {
  double dt_s = 0.1;
  double soc0 = 1.0;
  std::optional<double> cutoff_v;  // stop at the first sample at or below it
  Integrator integrator = Integrator::kEuler;
};

struct SimulationResult {
  std::vector<SimulationSample> samples;
  bool reached_cutoff = false;
  double cutoff_time_s = 0;  // interpolated within the step, when reached
};

// Steps the model from the profile's start to its end. A power profile is
// turned into current at each step as i = P / V, with V the model's terminal
// voltage at the start of the step.
SimulationResult simulate(const BatteryModel& model, const LoadProfile& profile, const SimulationOptions& options);

}  // namespace hilstand
