#pragma once
// Simulated bench runs of the sample plan for the prognoser tests: the shipped
// B1,2 current profile replayed on two packs with a parasitic resistance
// switched in at 200 s (prognosis/recorded_run.h), and the prognoser run over
// them. Runs are cached per case: several tests look at the same run.

#include <fmt/format.h>

#include <map>
#include <sstream>
#include <string>
#include <tuple>
#include <vector>

#include "model/load_profile.h"
#include "prognosis/recorded_run.h"
#include "prognosis_fixtures.h"

namespace hilstand::testing {

inline LoadProfile sample_b12_current() {
  return load_profile(std::string(HILSTAND_SOURCE_DIR) + "/profiles/currents/edge540-sample-b12.csv");
}

struct BenchCase {
  RecordedRun run;
  std::vector<PrognosisReport> reports;
};

// The default pack twice, low noise (0.05 A, 5 mV per pack, the paper's
// low-noise case), seed 1; the prognoser with its defaults except `samples`
// Monte Carlo draws for the probability (fewer than the default 2500 to keep
// the suite fast; the assertions on it have margins of tens of percent).
inline const BenchCase& bench_case(double R_p_ohm, std::size_t samples = 500) {
  static std::map<std::pair<double, std::size_t>, BenchCase> cache;
  auto it = cache.find({R_p_ohm, samples});
  if (it != cache.end()) return it->second;
  BenchRunSettings b;
  b.R_p_ohm = R_p_ohm;
  BenchCase c;
  c.run = simulate_bench_run(sample_b12_current(), {edge_pack(), edge_pack()}, b);
  PrognoserSettings s;
  s.completion.samples = samples;
  c.reports = prognose_run(c.run, {edge_pack(), edge_pack()}, sample_plan_demand(), s);
  return cache.emplace(std::make_pair(R_p_ohm, samples), std::move(c)).first->second;
}

// The predictions as a table, for failure messages.
inline std::string table(const std::vector<PrognosisReport>& reports) {
  std::ostringstream out;
  write_prognosis_csv(out, reports);
  return out.str();
}

}  // namespace hilstand::testing
