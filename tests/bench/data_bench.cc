// hilstand-bench-data: how fast the recorded-data reader (src/data) reads a
// large file, in rows per second (issue target: at least 1 million for a plain
// CSV). The files are written once to the temp directory, outside the timed loops.

#include <benchmark/benchmark.h>
#include <fmt/format.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "data/recording.h"

namespace {

namespace fs = std::filesystem;
constexpr int kRows = 1'000'000;

// A 10 Hz discharge: time, current, voltage, in hilstand's CSV or as an Arbin
// export with its date and bookkeeping columns (7 more, read past).
std::string write_file(const std::string& name, bool arbin) {
  const fs::path path = fs::temp_directory_path() / fmt::format("hilstand-bench-data-{}-{}", ::getpid(), name);
  std::ofstream out(path, std::ios::binary);
  out << (arbin ? "Data_Point,Test_Time(s),Date_Time,Step_Time(s),Step_Index,Cycle_Index,Current(A),Voltage(V),"
                  "Charge_Capacity(Ah),Discharge_Capacity(Ah)\n"
                : "time_s,current_a,voltage_v\n");
  std::string line;
  for (int k = 0; k < kRows; ++k) {
    const double t = 0.1 * k, i = 20.0 + 0.001 * (k % 97), v = 21.0 - 4e-6 * k;
    line = arbin ? fmt::format("{},{:.1f},12/10/2026 09:00:00.000,{:.1f},2,1,{:.4f},{:.5f},0,{:.6f}\n", k + 1, t, t, -i,
                               v, 1e-5 * k)
                 : fmt::format("{:.1f},{:.4f},{:.5f}\n", t, i, v);
    out << line;
  }
  return path.string();
}

void read(benchmark::State& state, bool arbin) {
  static const std::string plain = write_file("plain.csv", false);
  static const std::string export_file = write_file("arbin.csv", true);
  const std::string& path = arbin ? export_file : plain;
  std::size_t rows = 0;
  for (auto _ : state) {
    const auto r = hilstand::data::read_recording(path);
    rows = r.size();
    benchmark::DoNotOptimize(r.current_a.data());
  }
  state.counters["rows_per_s"] =
      benchmark::Counter(static_cast<double>(rows) * static_cast<double>(state.iterations()), benchmark::Counter::kIsRate);
  state.counters["MB"] = static_cast<double>(fs::file_size(path)) / 1e6;
}

void BM_ReadPlainCsv(benchmark::State& state) { read(state, false); }
BENCHMARK(BM_ReadPlainCsv)->Unit(benchmark::kMillisecond);
void BM_ReadArbinExport(benchmark::State& state) { read(state, true); }
BENCHMARK(BM_ReadArbinExport)->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  for (const char* name : {"plain.csv", "arbin.csv"}) {
    std::error_code ec;
    fs::remove(fs::temp_directory_path() / fmt::format("hilstand-bench-data-{}-{}", ::getpid(), name), ec);
  }
  return 0;
}
