// Golden regression of the online prognoser: a checked-in simulated
// run of the sample plan with 5 ohm switched in at 200 s, and its checked-in
// `hilstand prognose` output. The test reruns the prognoser on the checked-in
// run and fails when any number moves beyond the tolerances below, so a change
// in the numbers is always a visible, reviewed change of the data files.
//
// Regenerate (after a change that is meant to move the numbers):
//   HILSTAND_REGENERATE_GOLDEN=1 build-<you>/tests/prognosis_tests --gtest_filter='Golden.*'
// which rewrites tests/prognosis/data/sample-5ohm-run.csv (from the generator
// below) and sample-5ohm-prognose.csv (from the prognoser). The output is what
//   hilstand prognose --battery profiles/batteries/edge540-pack.toml
//     --plan profiles/flightplans/edge540-sample.toml --data tests/prognosis/data/sample-5ohm-run.csv
// prints: the command's defaults are PrognoserSettings{}.

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "bench_runs.h"

namespace hilstand {
namespace {

using namespace hilstand::testing;

const std::string kDataDir = std::string(HILSTAND_SOURCE_DIR) + "/tests/prognosis/data/";
const std::string kRunPath = kDataDir + "sample-5ohm-run.csv";
const std::string kOutputPath = kDataDir + "sample-5ohm-prognose.csv";

bool regenerate() {
  const char* v = std::getenv("HILSTAND_REGENERATE_GOLDEN");
  return v != nullptr && std::string(v) == "1";
}

// The true packs of the golden run: pack 2 slightly weaker (q_max 150 C lower,
// R_s 10 % higher), as real packs differ (paper Section 3: only q_max and R_s
// vary); the prognoser is given the default set for both, as the command is.
std::vector<BatteryParams> true_packs() {
  BatteryParams weak = edge_pack();
  weak.q_max_c -= 150.0;
  weak.R_s_ohm *= 1.1;
  return {edge_pack(), weak};
}
BenchRunSettings golden_settings() {
  BenchRunSettings s;
  s.R_p_ohm = 5.0;
  s.switch_time_s = 200.0;
  s.current_sigma_a = 0.05;
  s.pack_voltage_sigma_v = 0.005;
  s.seed = 540;
  return s;
}

std::vector<PrognosisReport> prognose_checked_in_run() {
  return prognose_run(read_recorded_run(kRunPath), {edge_pack(), edge_pack()}, sample_plan_demand(), PrognoserSettings{});
}

struct Row {
  std::vector<double> numbers;  // every column but the verdict
  std::string verdict;
};
struct Csv {
  std::string header;
  std::vector<Row> rows;
};
Csv parse_prognosis_csv(std::istream& in) {
  Csv c;
  std::getline(in, c.header);
  for (std::string line; std::getline(in, line);) {
    if (line.empty()) continue;
    Row r;
    std::stringstream fields(line);
    for (std::string f; std::getline(fields, f, ',');) {
      if (f == "safe" || f == "uncertain" || f == "unsafe") {
        r.verdict = f;
      } else {
        r.numbers.push_back(std::stod(f));  // stod reads inf and nan
      }
    }
    c.rows.push_back(std::move(r));
  }
  return c;
}

TEST(Golden, GeneratorReproducesTheCheckedInRun) {
  const RecordedRun sim = simulate_bench_run(sample_b12_current(), true_packs(), golden_settings());
  if (regenerate()) {
    std::ofstream out(kRunPath, std::ios::trunc);
    write_recorded_run_csv(out, sim);
    GTEST_SKIP() << "regenerated " << kRunPath;
  }
  const RecordedRun file = read_recorded_run(kRunPath);
  ASSERT_EQ(file.samples.size(), sim.samples.size());
  ASSERT_EQ(file.pack_count(), 2u);
  // The file holds 4 decimals of current and 5 of voltage (write_recorded_run_csv).
  for (std::size_t k = 0; k < sim.samples.size(); ++k) {
    const auto& a = file.samples[k];
    const auto& b = sim.samples[k];
    ASSERT_NEAR(a.time_s, b.time_s, 1e-9) << "row " << k;
    ASSERT_NEAR(a.battery_current_a, b.battery_current_a, 0.51e-4) << "row " << k;
    ASSERT_NEAR(a.motor_current_a, b.motor_current_a, 0.51e-4) << "row " << k;
    for (std::size_t p = 0; p < 2; ++p) ASSERT_NEAR(a.pack_voltage_v[p], b.pack_voltage_v[p], 0.51e-5) << "row " << k;
  }
}

// Tolerances, and why. The computation is deterministic: on one build the
// numbers repeat exactly. Between builds they may differ in the last bits
// (floating-point contraction into FMA, the vector width the trajectory kernel
// runs at on a given CPU), about 1e-12. So: SOC 1e-6 absolute, times 1e-3 s,
// R_p 1e-6 relative (a millionth: far above rounding, far below anything a user
// would read); the probability 0.002 (5 of its 2500 samples, which a last-bit
// change could flip if they sit on the cut-off boundary); verdict and detection
// exactly.
TEST(Golden, PrognoseReproducesTheCheckedInOutput) {
  const std::vector<PrognosisReport> reports = prognose_checked_in_run();
  std::stringstream now;
  write_prognosis_csv(now, reports);
  if (regenerate()) {
    std::ofstream out(kOutputPath, std::ios::trunc);
    out << now.str();
    GTEST_SKIP() << "regenerated " << kOutputPath;
  }
  std::ifstream file(kOutputPath);
  ASSERT_TRUE(file) << kOutputPath;
  const Csv expected = parse_prognosis_csv(file);
  const Csv actual = parse_prognosis_csv(now);
  ASSERT_EQ(actual.header, expected.header);
  ASSERT_EQ(actual.rows.size(), expected.rows.size());
  // Columns: time_s, soc_eom_min/median/max, eod_min/median/max_s, [verdict], probability, detected, rp_ohm.
  const double tolerance[] = {1e-6, 1e-6, 1e-6, 1e-6, 1e-3, 1e-3, 1e-3, 0.002, 0.0, -1e-6};  // negative: relative
  for (std::size_t k = 0; k < expected.rows.size(); ++k) {
    const Row& e = expected.rows[k];
    const Row& a = actual.rows[k];
    ASSERT_EQ(a.numbers.size(), 10u);
    ASSERT_EQ(e.numbers.size(), 10u);
    EXPECT_EQ(a.verdict, e.verdict) << "row " << k << " at " << e.numbers[0] << " s";
    for (std::size_t c = 0; c < 10; ++c) {
      const double x = e.numbers[c], y = a.numbers[c];
      if (std::isinf(x) || std::isinf(y)) {
        EXPECT_EQ(x, y) << "row " << k << " column " << c;
        continue;
      }
      const double tol = tolerance[c] >= 0 ? tolerance[c] : -tolerance[c] * std::abs(x);
      EXPECT_NEAR(y, x, tol) << "row " << k << " at " << e.numbers[0] << " s, column " << c;
    }
  }
}

// The checked-in output must itself show the 5 ohm story, so a regeneration
// that silently broke the prognoser would not pass review unnoticed.
TEST(Golden, CheckedInOutputShowsTheFiveOhmRun) {
  std::ifstream file(kOutputPath);
  ASSERT_TRUE(file) << kOutputPath;
  const Csv c = parse_prognosis_csv(file);
  ASSERT_EQ(c.rows.size(), 28u);  // 0, 30, ..., 810 s
  EXPECT_EQ(c.rows[6].numbers[8], 0.0);  // 180 s: nothing detected
  EXPECT_EQ(c.rows[7].numbers[8], 1.0);  // 210 s: detected
  EXPECT_NEAR(c.rows[7].numbers[9], 5.0, 0.25);
  EXPECT_NE(c.rows[7].verdict, "safe");
  EXPECT_EQ(c.rows.back().verdict, "safe");
}

}  // namespace
}  // namespace hilstand
