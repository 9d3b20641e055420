#pragma once
// Fig. 6, measured: the battery power V_string * i_battery at every sample and
// its cumulative energy.

#include <vector>

#include "report/report_data.h"

namespace hilstand::report {

// Cumulative energy in Wh of a zero-order-held power series (a NaN power adds nothing).
std::vector<double> cumulative_wh(const std::vector<double>& time_s, const std::vector<double>& power_w);

// A PowerSeries with the measured power and energy filled in, on the samples' time axis.
PowerSeries measured_power(const SampleSeries& s);

}  // namespace hilstand::report
