#pragma once
// The live analysis of a run: the online prognoser (src/prognosis/prognoser.h)
// fed every sample, its outputs turned into the store's rows. In real time the
// predictions run on a PredictionPool's worker (one shared by every run, or
// the analysis's own) with the run's own MissionPredictor, so the 10 Hz loop
// never waits for one; in virtual time they run inline, so a run replays
// identically.

#include <chrono>
#include <condition_variable>
#include <memory>
#include <mutex>
#include <optional>
#include <vector>

#include "analysis/prediction_pool.h"
#include "prognosis/prognoser.h"
#include "runner/runner.h"

namespace hilstand::analysis {

class PrognoserAnalysis : public LiveAnalysis {
 public:
  // In real time the predictions go to `pool` (shared by the runs of one
  // process; it must outlive this), or to a pool of one worker of its own.
  PrognoserAnalysis(std::vector<BatteryParams> packs, const PowerDemand& demand, PrognoserSettings settings,
                    bool real_time, PredictionPool* pool = nullptr);
  ~PrognoserAnalysis() override;
  PrognoserAnalysis(const PrognoserAnalysis&) = delete;
  PrognoserAnalysis& operator=(const PrognoserAnalysis&) = delete;

  AnalysisOutput on_sample(const SampleRow& s) override;
  AnalysisOutput finish() override;
  // The latest prediction, and the parasitic load detected (or ended) with its estimate.
  std::string status_line() const override;

  int predictions_skipped() const override { return skipped_; }
  bool predicting() const override;  // real time: one was due while the last still ran
  int predictions_stale() const;  // real time: dropped after waiting longer than the pool's max_wait

 private:
  void predict_on_worker(std::shared_ptr<const PrognoserSnapshot> snapshot);
  void take_finished(AnalysisOutput& out);
  void add_prediction(const PrognosisReport& r, AnalysisOutput& out);

  Prognoser prognoser_;
  bool real_time_;
  int episode_ = 0;            // the last parasitic-load episode announced
  bool episode_open_ = false;  // that episode's load is present
  double episode_R_p_ohm_ = 0; // its median so far
  int skipped_ = 0;
  std::string status_;
  double onset_s_ = 0;  // the open episode's onset, for the status line
  std::vector<double> voltages_;

  // Real time only: one prediction in the pool at a time.
  std::optional<MissionPredictor> worker_predictor_;
  std::unique_ptr<PredictionPool> own_pool_;
  PredictionPool* pool_ = nullptr;
  mutable std::mutex mutex_;
  std::condition_variable wake_;
  std::optional<PrognosisReport> finished_;
  bool busy_ = false;  // a prediction is queued or running
  int stale_ = 0;
};

}  // namespace hilstand::analysis
