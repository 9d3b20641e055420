#pragma once
// One run's prognostic metrics: its mission result (cut-off, completed or
// unknown), the first unsafe verdict, the verdict tally and, for a cut-off
// run, the EOD metrics (metrics.h) against the true cut-off time.

#include "report/metrics.h"
#include "report/report_data.h"

namespace hilstand::report {

// From the run's outcome, cut-off time and predictions (which must be read).
RunMetrics run_metrics(const RunData& run, const MetricsOptions& options);

}  // namespace hilstand::report
