// The live predictions' workers: every job runs or is dropped as stale, never
// both and never neither; a job that waited past the bound is dropped; and
// runs sharing one pool skip and count what they cannot get done, with the
// 10 Hz caller never waiting for a prediction.

#include "analysis/prediction_pool.h"

#include <gtest/gtest.h>
#include <sys/resource.h>
#include <unistd.h>

#include <atomic>
#include <future>
#include <string>

#include "analysis/make_analysis.h"
#include "experiments/experiment.h"

namespace hilstand::analysis {
namespace {

using namespace std::chrono_literals;

TEST(PredictionPool, EveryJobRunsOnceOrIsDroppedOnce) {
  std::atomic<int> ran{0}, dropped{0};
  {
    PredictionPool pool(2, 10s);
    for (int k = 0; k < 200; ++k) pool.submit([&] { ++ran; }, [&] { ++dropped; });
  }  // the destructor lets every queued job finish
  EXPECT_EQ(ran + dropped, 200);
  EXPECT_EQ(dropped, 0);
}

TEST(PredictionPool, AJobThatWaitedPastTheBoundIsDroppedAndCounted) {
  PredictionPool pool(1, 20ms);
  std::promise<void> release;
  std::shared_future<void> gate = release.get_future().share();
  std::atomic<bool> late_ran{false}, late_dropped{false};
  pool.submit([gate] { gate.wait(); }, [] {});  // holds the only worker
  pool.submit([&] { late_ran = true; }, [&] { late_dropped = true; });
  std::this_thread::sleep_for(60ms);  // longer than the bound: the second job's answer would be stale
  release.set_value();
  for (int i = 0; i < 500 && !late_ran && !late_dropped; ++i) std::this_thread::sleep_for(2ms);
  EXPECT_TRUE(late_dropped);
  EXPECT_FALSE(late_ran);
  const auto st = pool.stats();
  EXPECT_EQ(st.submitted, 2u);
  EXPECT_EQ(st.run, 1u);
  EXPECT_EQ(st.stale, 1u);
}

TEST(PredictionPool, NiceWorkersYieldToTheLoop) {
  const int loop = ::getpriority(PRIO_PROCESS, static_cast<id_t>(::gettid()));
  std::promise<int> seen;
  {
    PredictionPool pool(1, 10s, 10);
    pool.submit([&] { seen.set_value(::getpriority(PRIO_PROCESS, static_cast<id_t>(::gettid()))); }, [] {});
  }
  EXPECT_EQ(seen.get_future().get(), std::min(loop + 10, 19));
  EXPECT_EQ(::getpriority(PRIO_PROCESS, static_cast<id_t>(::gettid())), loop);  // the caller's own is untouched
}

TEST(PredictionPool, SizedToTheMachineByDefault) {
  PredictionPool pool;
  EXPECT_EQ(pool.workers(), std::max(1u, std::thread::hardware_concurrency()));
}

// Two runs in real time on one worker, each prediction slow (10 000 sampled
// demands for its completion probability, four times the default: about
// 0.1 s each in a Release build, seconds under ThreadSanitizer, and in every
// build far longer than feeding the 300 ticks between two predictions) and
// one due every 30 s of a run fed far faster than real time: each run keeps
// at most one prediction in the pool, skips and counts the rest, and
// finishing waits for the one in flight, whose row is kept.
TEST(PredictionPool, RunsSharingAPoolSkipAndCountWhatItCannotKeepUpWith) {
  const auto plan = experiments::load_plan(std::string(HILSTAND_SOURCE_DIR) + "/experiments/paper-nominal.toml");
  experiments::Experiment e = plan.experiments.at(0);
  e.prognoser.completion_samples = 10'000;
  PredictionPool pool(1, 10s);
  std::vector<std::unique_ptr<PrognoserAnalysis>> runs;
  for (int k = 0; k < 2; ++k) runs.push_back(make_live_analysis(e, Timing::kRealTime, &pool));
  std::vector<std::size_t> predictions(runs.size(), 0);
  for (int tick = 1; tick <= 3000; ++tick) {  // 300 s of run time: 10 predictions due each
    SampleRow s;
    s.time_s = 0.1 * tick;
    s.set_current_a = s.cycler_current_a = s.battery_current_a = 20.0;
    s.string_voltage_v = 40.0;
    s.pack_voltage_v[0] = s.pack_voltage_v[1] = 20.0;
    for (std::size_t r = 0; r < runs.size(); ++r) predictions[r] += runs[r]->on_sample(s).predictions.size();
  }
  for (std::size_t r = 0; r < runs.size(); ++r) {
    const AnalysisOutput last = runs[r]->finish();
    predictions[r] += last.predictions.size();
    EXPECT_GE(predictions[r], 1u) << "run " << r;
    EXPECT_GT(runs[r]->predictions_skipped(), 0) << "run " << r;
    EXPECT_EQ(static_cast<int>(predictions[r]) + runs[r]->predictions_skipped() + runs[r]->predictions_stale(), 11)
        << "run " << r << ": every prediction due (at 0 s and every 30 s) is made, skipped or dropped";
    bool said = false;
    for (const auto& ev : last.events) said = said || ev.detail.find("prediction(s) skipped") != std::string::npos;
    EXPECT_TRUE(said);
  }
  const auto st = pool.stats();
  EXPECT_LE(st.max_queued, runs.size());  // never more than one a run
}

}  // namespace
}  // namespace hilstand::analysis
