#pragma once
// RunRecorder onto the SQLite results store: one run's rows into one run id,
// through the single-run ResultsStore or through a StoreWriter shared by many
// concurrent runs. Either way an event or a step is durable when the call
// returns, and flush() returns only when every row of this run is.

#include <cstdint>

#include "runner/runner.h"
#include "store/results_store.h"
#include "store/store_writer.h"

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

// One of many runs writing through one StoreWriter. A StoreError from any
// call (this run's rows failed, its queue is full, the store failed) ends the
// run through the runner's RecorderFailure path, as with StoreRecorder.
// With Events::kPosted (runs sharing one loop, the orchestrator) an event or
// a step is committed at once by the writer's thread but the call does not
// wait for it; flush() does.
class SharedStoreRecorder : public RunRecorder {
 public:
  enum class Events { kDurableOnReturn, kPosted };
  SharedStoreRecorder(store::StoreWriter& writer, std::int64_t run_id, Events events = Events::kDurableOnReturn)
      : writer_(writer), run_id_(run_id), posted_(events == Events::kPosted) {}

  void sample(const SampleRow& s) override { writer_.add_sample(run_id_, s); }
  void estimate(const EstimateRow& e) override { writer_.add_estimate(run_id_, e); }
  void parasitic(const ParasiticRow& p) override { writer_.add_parasitic(run_id_, p); }
  void prediction(const PredictionRow& p) override { writer_.add_prediction(run_id_, p); }
  void event(const EventRow& e) override {
    if (posted_) {
      writer_.post_event(run_id_, e);
    } else {
      writer_.add_event(run_id_, e);
    }
  }
  void step(const StepRow& s) override {
    if (posted_) {
      writer_.post_step(run_id_, s);
    } else {
      writer_.add_step(run_id_, s);
    }
  }
  void flush() override { writer_.flush(run_id_); }

 private:
  store::StoreWriter& writer_;
  std::int64_t run_id_;
  bool posted_;
};

}  // namespace hilstand
