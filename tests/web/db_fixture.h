#pragma once
// A real results database written through store::ResultsStore, as a run
// writes it, for the live view's tests and benchmarks to read.

#include <fmt/format.h>

#include <chrono>
#include <filesystem>
#include <memory>
#include <string>

#include "store/results_store.h"
#include "support/temp_dir.h"

#include "support/temp_dir.h"

namespace hilstand::web::testing {

class TestDb {
 public:
  TestDb() : path_(tmp_.file("results.db")) {
    store_ = std::make_unique<store::ResultsStore>(path_);
  }
  ~TestDb() { store_.reset(); }
  TestDb(const TestDb&) = delete;
  TestDb& operator=(const TestDb&) = delete;

  const std::string& path() const { return path_; }
  const std::string& dir() const { return dir_; }
  store::ResultsStore& store() { return *store_; }

  std::int64_t begin(const std::string& name, double profile_end_s = 60) {
    RunHeader h;
    h.experiment_name = name;
    h.experiment_path = dir_ + "/" + name + ".toml";
    h.experiment_text = "[experiment]\nname = \"" + name + "\"\n";
    h.hilstand_version = "test";
    h.stand_identity = "test stand";
    h.started_at = std::chrono::system_clock::now();
    h.profile_end_s = profile_end_s;
    return store_->begin_run(h);
  }
  // Samples at 10 Hz from tick `from` to tick `to` (inclusive), time k * 0.1 s.
  void samples(std::int64_t run, long from, long to) {
    for (long k = from; k <= to; ++k) {
      SampleRow s;
      s.time_s = static_cast<double>(k) * 0.1;
      s.battery_current_a = 20;
      s.cycler_current_a = 20;
      s.string_voltage_v = 40 - 0.001 * static_cast<double>(k);
      s.pack_voltage_v[0] = 20 - 0.0005 * static_cast<double>(k);
      s.pack_voltage_v[1] = 20 - 0.0006 * static_cast<double>(k);
      store_->add_sample(run, s);
      for (int p = 1; p <= 2; ++p) {
        EstimateRow e;
        e.time_s = s.time_s;
        e.pack = p;
        e.soc = 1 - 0.0001 * static_cast<double>(k);
        e.soc_std = 0.01;
        store_->add_estimate(run, e);
      }
    }
  }
  void prediction(std::int64_t run, double time_s, Verdict v, double p) {
    PredictionRow r;
    r.time_s = time_s;
    r.soc_eom_min = 0.1;
    r.soc_eom_median = 0.2;
    r.soc_eom_max = 0.3;
    r.eod_time_min_s = 500;
    r.eod_time_median_s = 600;
    r.eod_time_max_s = 700;
    r.verdict = v;
    r.probability_complete = p;
    store_->add_prediction(run, r);
  }
  void flush() { store_->flush(); }

 private:
  hilstand::testing::TempDir tmp_{"hilstand-web"};
  std::string dir_ = tmp_.path().string();
  std::string path_;
  std::unique_ptr<store::ResultsStore> store_;
};

}  // namespace hilstand::web::testing
