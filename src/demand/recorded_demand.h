#pragma once
// The prognoser's demand from a recorded profile instead of a flight plan: a
// real flight log (or any current or power profile) becomes the string's
// power demand, with the same ±bounds as a plan's (Section 4.1). A power
// profile is the demand as it is; a current profile is turned into power by
// the model: the string's packs (model/battery_string.h) stepped along the
// current from the run's initial SOC, P = V i at each sample. Either is held
// between samples and resampled at the predictor's step.

#include <vector>

#include "demand/power_demand.h"
#include "model/battery_model.h"
#include "model/load_profile.h"

namespace hilstand {

// packs and initial_soc: the string the run models (used for a current profile only).
// Power drawn back into the packs (regeneration) counts as 0 W demand, as a plan's does.
PowerDemand recorded_power_demand(const LoadProfile& profile, const std::vector<BatteryParams>& packs,
                                  double initial_soc, double lower_fraction, double upper_fraction, double dt_s = 0.1);

}  // namespace hilstand
