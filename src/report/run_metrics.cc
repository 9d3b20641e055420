// One run's prognostic metrics (run_metrics.h).

#include "report/run_metrics.h"

#include <vector>

namespace hilstand::report {

const char* to_string(MissionResult r) {
  switch (r) {
    case MissionResult::kCompleted: return "completed";
    case MissionResult::kCutoff: return "cut-off";
    case MissionResult::kUnknown: break;
  }
  return "unknown";
}

RunMetrics run_metrics(const RunData& run, const MetricsOptions& options) {
  RunMetrics m;
  if (run.cutoff_time_s) {
    m.result = MissionResult::kCutoff;
  } else if (run.info.outcome == RunOutcome::kCompleted) {
    m.result = MissionResult::kCompleted;
  }
  const auto& p = run.predictions;
  for (std::size_t i = 0; i < p.time_s.size(); ++i) {
    if (p.verdict[i] == Verdict::kUnsafe) {
      m.first_unsafe_s = p.time_s[i];
      break;
    }
  }
  if (m.result == MissionResult::kUnknown) return m;
  m.verdicts = tally_verdicts(p.verdict, m.result == MissionResult::kCompleted);
  if (m.result == MissionResult::kCutoff) {
    std::vector<EodPrediction> eod;
    for (std::size_t i = 0; i < p.time_s.size(); ++i) {
      eod.push_back({p.time_s[i], p.eod_min_s[i], p.eod_median_s[i], p.eod_max_s[i]});
    }
    m.eod = eod_metrics(eod, *run.cutoff_time_s, options);
  }
  return m;
}

}  // namespace hilstand::report
