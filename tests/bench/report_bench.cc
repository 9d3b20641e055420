// hilstand-bench-report: how long `hilstand report` takes to build the whole
// paper campaign's report (5 runs of 810 s at 10 Hz with estimates, predictions
// and parasitic estimates) from a real SQLite database.
//   hilstand-bench-report                       the benchmarks
//   hilstand-bench-report --write-fixture=DIR   only write DIR/campaign.db (for tools/bench-report)

#include <benchmark/benchmark.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sstream>

#include "../report/campaign_fixture.h"
#include "report/html_report.h"
#include "report/report_data.h"

namespace {

namespace fs = std::filesystem;
using hilstand::report::testing::kNoResistor;

hilstand::report::testing::FixtureOptions paper_campaign() {
  hilstand::report::testing::FixtureOptions o;
  o.rp_ohm = {kNoResistor, kNoResistor, 10, 5, 1};  // the sample flight, nominal, and the three injected loads
  o.prediction_interval_s = 5;
  return o;
}

struct Fixture {
  fs::path dir = fs::temp_directory_path() / fmt::format("hilstand-bench-report-{}", ::getpid());
  std::string db;
  std::int64_t campaign_id = 0;
  Fixture() {
    fs::create_directories(dir);
    db = (dir / "campaign.db").string();
    campaign_id = hilstand::report::testing::write_fixture_campaign(db, HILSTAND_SOURCE_DIR, paper_campaign()).campaign_id;
  }
  ~Fixture() { fs::remove_all(dir); }
};

Fixture& fixture() {
  static Fixture f;  // built once, outside the timed loops
  return f;
}

void BM_LoadCampaign(benchmark::State& state) {
  auto& f = fixture();
  for (auto _ : state) {
    auto d = hilstand::report::load_report_data(f.db, {{}, f.campaign_id});
    benchmark::DoNotOptimize(d.runs.data());
  }
}
BENCHMARK(BM_LoadCampaign)->Unit(benchmark::kMillisecond);

void BM_WriteHtml(benchmark::State& state) {
  auto& f = fixture();
  const auto d = hilstand::report::load_report_data(f.db, {{}, f.campaign_id});
  std::size_t bytes = 0;
  for (auto _ : state) {
    std::ostringstream out;
    hilstand::report::write_html_report(d, {}, out);
    bytes = out.str().size();
  }
  state.counters["html_MB"] = static_cast<double>(bytes) / 1e6;
}
BENCHMARK(BM_WriteHtml)->Unit(benchmark::kMillisecond);

// What `hilstand report --campaign 1 -o FILE` does after parsing its arguments.
void BM_CampaignReportToFile(benchmark::State& state) {
  auto& f = fixture();
  const std::string out_path = (f.dir / "report.html").string();
  for (auto _ : state) {
    const auto d = hilstand::report::load_report_data(f.db, {{}, f.campaign_id});
    std::ofstream out(out_path, std::ios::binary | std::ios::trunc);
    hilstand::report::write_html_report(d, {}, out);
  }
  state.counters["html_MB"] = static_cast<double>(fs::file_size(out_path)) / 1e6;
}
BENCHMARK(BM_CampaignReportToFile)->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  for (int i = 1; i < argc; ++i) {
    constexpr const char* kFlag = "--write-fixture=";
    if (std::strncmp(argv[i], kFlag, std::strlen(kFlag)) == 0) {
      const fs::path dir = argv[i] + std::strlen(kFlag);
      fs::create_directories(dir);
      const std::string db = (dir / "campaign.db").string();
      fs::remove(db);
      const auto c = hilstand::report::testing::write_fixture_campaign(db, HILSTAND_SOURCE_DIR, paper_campaign());
      std::cout << db << " campaign " << c.campaign_id << "\n";
      return 0;
    }
  }
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
