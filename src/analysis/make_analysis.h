#pragma once
// The one factory of a run's analysis. `hilstand run` builds the live analysis
// here, `hilstand reprocess` its re-analyses: the same settings (RunSettings)
// make the same prognoser, and the only difference is the timing. In real
// time the predictions run on a worker thread so the 10 Hz loop never waits
// for one; inline they run in the sample's own call, so a virtual-time run and
// every re-analysis replay identically.

#include <memory>
#include <string>
#include <vector>

#include "analysis/prognoser_analysis.h"
#include "analysis/run_settings.h"
#include "demand/power_demand.h"
#include "experiments/experiment.h"
#include "model/battery_model.h"

namespace hilstand::analysis {

enum class Timing { kRealTime, kInline };

// What the prognoser is built from besides its settings (run_inputs/run_inputs.h).
using AnalysisInputs = run_inputs::RunInputs;

// A stored run's: the battery files and the flight plan (or recorded demand)
// named in `s`, from `files` (the copies stored with the run, else the disk).
// Throws InputError for a file that is missing or does not load.
AnalysisInputs inputs_from_files(const RunSettings& s, const RunFiles& files);

// A run about to start: the packs the experiment already loaded and checked
// (the same files with the same q_max and R_s), and its flight plan's demand.
// Throws InputError for a flight plan that does not load.
AnalysisInputs inputs_from_experiment(const experiments::Experiment& e, const RunSettings& s);

// In real time the predictions go to `pool` when given (the runs of one
// process sharing the machine's workers), else to the analysis's own worker.
std::unique_ptr<PrognoserAnalysis> make_analysis(const RunSettings& s, AnalysisInputs inputs, Timing timing,
                                                 PredictionPool* pool = nullptr);

// The live analysis of `e` about to run: run_settings(e) and the experiment's
// inputs. Throws InputError for a flight plan that does not load.
std::unique_ptr<PrognoserAnalysis> make_live_analysis(const experiments::Experiment& e, Timing timing,
                                                      PredictionPool* pool = nullptr);

}  // namespace hilstand::analysis
