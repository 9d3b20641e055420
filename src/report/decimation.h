#pragma once
// Min/max decimation of a run's long series for the page (decimation_indices,
// declared in report_data.h, picks the points; decimate applies it).

#include <cstddef>

#include "report/report_data.h"

namespace hilstand::report {

// Reduces every series of `run` longer than max_points (samples and power on
// one time axis, each pack's estimates, the parasitic estimates) and counts
// them in run.decimated_series.
void decimate(RunData& run, std::size_t max_points);

}  // namespace hilstand::report
