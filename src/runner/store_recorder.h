#pragma once
// RunRecorder onto the SQLite results store: one run's rows into one run id.

#include <cstdint>

#include "runner/runner.h"
#include "store/results_store.h"

namespace hilstand {

class StoreRecorder : public RunRecorder {
 public:
  StoreRecorder(store::ResultsStore& store, std::int64_t run_id) : store_(store), run_id_(run_id) {}

  void sample(const SampleRow& s) override { store_.add_sample(run_id_, s); }
  void estimate(const EstimateRow& e) override { store_.add_estimate(run_id_, e); }
  void parasitic(const ParasiticRow& p) override { store_.add_parasitic(run_id_, p); }
  void prediction(const PredictionRow& p) override { store_.add_prediction(run_id_, p); }
  void event(const EventRow& e) override { store_.add_event(run_id_, e); }
  void step(const StepRow& s) override { store_.add_step(run_id_, s); }
  void flush() override { store_.flush(); }

 private:
  store::ResultsStore& store_;
  std::int64_t run_id_;
};

}  // namespace hilstand
