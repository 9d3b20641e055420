#pragma once
// The live analysis of a run: the online prognoser (src/prognosis/prognoser.h)
// fed every sample, its outputs turned into the store's rows. In real time the
// predictions run on a worker thread with its own MissionPredictor, so the
// 10 Hz loop never waits for one; in virtual time they run inline, so a run
// replays identically.

#include <condition_variable>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "prognosis/prognoser.h"
#include "runner/runner.h"

namespace hilstand {

class PrognoserAnalysis : public LiveAnalysis {
 public:
  PrognoserAnalysis(std::vector<BatteryParams> packs, const PowerDemand& demand, PrognoserSettings settings,
                    bool real_time);
  ~PrognoserAnalysis() override;
  PrognoserAnalysis(const PrognoserAnalysis&) = delete;
  PrognoserAnalysis& operator=(const PrognoserAnalysis&) = delete;

  AnalysisOutput on_sample(const SampleRow& s) override;
  AnalysisOutput finish() override;
  std::string status_line() const override { return status_; }

  int predictions_skipped() const { return skipped_; }  // real time: one was due while the last still ran

 private:
  void worker_loop();
  void take_finished(AnalysisOutput& out);
  void add_prediction(const PrognosisReport& r, AnalysisOutput& out);

  Prognoser prognoser_;
  bool real_time_;
  bool detected_ = false;
  int skipped_ = 0;
  std::string status_;
  std::vector<double> voltages_;

  // Real time only: one prediction in flight at a time.
  std::optional<MissionPredictor> worker_predictor_;
  std::mutex mutex_;
  std::condition_variable wake_;
  std::optional<PrognoserSnapshot> pending_;
  std::optional<PrognosisReport> finished_;
  bool busy_ = false;
  bool quit_ = false;
  std::thread worker_;
};

}  // namespace hilstand
