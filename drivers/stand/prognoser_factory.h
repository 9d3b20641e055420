#pragma once
// The live analysis of a run on this stand: the prognoser, built from the
// experiment. Kept apart from the stand's device roles; the orchestration
// (src/campaign) receives it as CampaignOptions::make_analysis.

#include <memory>

#include "experiments/experiment.h"
#include "runner/runner.h"

namespace hilstand {

// The prognoser of an experiment: its packs, its flight plan's B1,2 demand, its
// prognoser settings; predictions on a worker thread when real_time. Throws
// InputError for a flight plan that does not load.
//
// For tests only: HILSTAND_TEST_PREDICTION_DELAY_MS (milliseconds, read here
// and nowhere else) makes every prediction that much slower, to show that a
// real-time run does not wait for them.
std::unique_ptr<LiveAnalysis> make_prognoser_analysis(const experiments::Experiment& e, bool real_time);

}  // namespace hilstand
