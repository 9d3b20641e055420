#pragma once
// Running experiments and campaigns end to end: open each experiment's stand
// through a StandProvider, run it through the runner, record it in the results
// store, and close the stand. Used by `hilstand run` and by the tests.

#include <atomic>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "campaign/stand_provider.h"
#include "experiments/experiment.h"
#include "runner/orchestrator.h"
#include "runner/runner.h"
#include "store/results_store.h"
#include "store/store_writer.h"

namespace hilstand {

struct CampaignRun;

struct CampaignOptions {
  int max_reconnects = 0;  // a lost link aborts the run unless this is > 0
  // Builds the live analysis (the prognoser) for an experiment. real_time is
  // the opened stand's (OpenStand::real_time) and given to the factory: in real
  // time the predictions must not hold the 10 Hz loop.
  std::function<std::unique_ptr<LiveAnalysis>(const experiments::Experiment&, bool real_time)> make_analysis;
  std::function<void(const std::string&)> log;  // one line at a time
  std::function<void(const experiments::Experiment&, const Progress&)> progress;
  // A run has ended and its end is recorded (its progress stops here).
  std::function<void(const experiments::Experiment&, const CampaignRun&)> ended;
  // A run has started (its row exists): `stop` stops it alone, as an operator
  // stop of that run (thread-safe; it may be called until `ended`); the
  // campaign goes on with its other runs.
  std::function<void(std::int64_t run_id, std::function<void()> stop)> started;
};

struct CampaignRun {
  std::int64_t run_id = 0;
  std::string name;
  int channel = 0;  // the channel it ran on
  int predictions_skipped = 0;  // LiveAnalysis::predictions_skipped at its end
  RunResult result;
  double duration_s = 0;
};

struct CampaignResult {
  std::int64_t campaign_id = 0;
  std::vector<CampaignRun> runs;
  bool stopped = false;  // the operator stopped it, or a stand was left unsafe; later experiments did not run
  OrchestratorStats orchestrator;  // runs in parallel: the loop's ticks, batches and timings
};

// Runs every experiment of `campaign` in order into `store`, each on the stand
// `stands` opens for it. An operator stop ends the current run (aborted) and
// skips the rest; so does a run whose stop left its stand unsafe. A stand that
// does not open still gets a `failed` run row saying why. Once a run's row
// exists, anything that goes wrong (the analysis, the relay bank, the
// simulator, an exception) ends that run `failed` with the reason. Throws only
// for what prevents recording at all (the store failing to begin a run).
CampaignResult run_campaign(const experiments::Campaign& campaign, store::ResultsStore& store,
                            StandProvider& stands, const CampaignOptions& options,
                            const std::atomic<bool>& stop_requested);

// Runs every experiment of a parallel campaign at once, on one thread (the
// Orchestrator): each on its own channel, or, when the campaign lists
// channels, started on the first free one and the rest as channels free up.
// Every run's rows go through `writer` (one connection, transactions across
// runs). Each run ends alone: its failure, its stop or its limits leave the
// others running. An operator stop ends every run (aborted) and starts no
// more; a run whose stop left its stand unsafe starts no more either (those
// running go on: their stands are their own). Results in the order the runs
// were started (by run id).
CampaignResult run_campaign_parallel(const experiments::Campaign& campaign, store::StoreWriter& writer,
                                     ParallelStandProvider& stands, const CampaignOptions& options,
                                     const std::atomic<bool>& stop_requested);

// The store settings of a run. docs/running.md ("Reliability") promises that a controller killed
// mid-run loses under 1 s of samples; see the derivation in campaign.cc.
store::StoreOptions run_store_options();

// "tick lateness over N ticks: median, 99th percentile, worst" of a real-time run.
std::string lateness_summary(std::vector<double> lateness_ms);

// The plan the runner follows for one experiment.
RunPlan make_run_plan(const experiments::Experiment& e, int max_reconnects);

}  // namespace hilstand
