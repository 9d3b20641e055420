#pragma once
// The rows one tick of a real run hands its store, for the store benches
// (store_writer_bench.cc, forward_bench.cc): at 10 Hz, a sample and two pack
// estimates every tick, a prediction of the string and of both packs every
// 2 s, and an event every 10 s (tick_has_event), which each bench writes its
// own way (waiting for it to be durable, or posted).

#include <cstdint>

#include "common/verdict.h"
#include "store/store_writer.h"

namespace hilstand::bench {

inline bool tick_has_event(int t) { return t % 100 == 99; }

// Tick `t`'s sample, estimates and predictions at `time_s`; returns how many rows it handed over.
inline std::int64_t add_tick_rows(store::StoreWriter& w, std::int64_t run, int t, double time_s) {
  std::int64_t rows = 3;
  SampleRow s;
  s.time_s = time_s;
  s.set_current_a = 20;
  s.cycler_current_a = 19.9;
  s.battery_current_a = 19.9;
  s.string_voltage_v = 40 - 0.001 * t;
  s.pack_voltage_v[0] = s.pack_voltage_v[1] = 20 - 0.0005 * t;
  w.add_sample(run, s);
  for (int pack = 1; pack <= 2; ++pack) {
    EstimateRow e;
    e.time_s = time_s;
    e.pack = pack;
    e.soc = 1 - 0.0001 * t;
    e.soc_std = 0.01;
    w.add_estimate(run, e);
  }
  if (t % 20 == 19) {
    for (int pack = 0; pack <= 2; ++pack) {
      PredictionRow p;
      p.time_s = time_s;
      if (pack > 0) p.pack = pack;
      p.soc_eom_median = 0.3;
      p.verdict = Verdict::kSafe;
      w.add_prediction(run, p);
      ++rows;
    }
  }
  return rows;
}

}  // namespace hilstand::bench
