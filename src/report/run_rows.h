#pragma once
// Reading one run for the report: the store's typed rows (store::ResultsReader)
// turned into the report's columnar series, streamed row by row, and the one
// prediction per time that speaks for the string.

#include <cstdint>
#include <vector>

#include "report/report_data.h"
#include "store/results_reader.h"

namespace hilstand::report {

// The run's header; the analysis fields are left for the caller. Throws
// InputError when there is no such run.
RunInfo read_run_info(store::ResultsReader& reader, std::int64_t run_id);
// Samples in time order; the battery current is the cycler's where the battery's
// was not measured. One voltage series per pack up to the highest pack any row
// has (at least two), NaN where a row has none for that pack.
SampleSeries read_samples(store::ResultsReader& reader, std::int64_t run_id);
std::vector<PackEstimates> read_estimates(store::ResultsReader& reader, std::int64_t analysis_id);
// The string-level rows when there are any, otherwise at each time the pack
// with the lowest median SOC at end of mission.
PredictionSeries read_predictions(store::ResultsReader& reader, std::int64_t analysis_id);
ParasiticSeries read_parasitic(store::ResultsReader& reader, std::int64_t analysis_id);
// The episodes of the rows, in time order: a new one wherever the episode
// number changes. Rows without a number (an analysis from before episodes were
// recorded) are one episode from the first row with an estimate.
std::vector<ParasiticEpisodeSpan> parasitic_episodes(const ParasiticSeries& q);

}  // namespace hilstand::report
