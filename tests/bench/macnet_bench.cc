// MacNet client round trip, (4,7) request to matched reply, against the test
// fake cycler (a thread speaking the real codec) over loopback TCP and over a
// pseudo-terminal. Reports the median and 99th percentile per repetition.

#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <vector>

#include "../macnet/fake_cycler.h"
#include "macnet/client.h"

namespace {

using namespace hilstand;

void report(benchmark::State& state, std::vector<double>& us) {
  if (us.empty()) return;
  std::sort(us.begin(), us.end());
  state.counters["p50_us"] = us[us.size() / 2];
  state.counters["p99_us"] = us[std::min(us.size() - 1, us.size() * 99 / 100)];
}

void round_trips(benchmark::State& state, const std::string& uri) {
  macnet::MacNetClient client(transport::make_stream(uri), [] { return std::chrono::steady_clock::now(); });
  std::vector<double> us;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    auto r = client.channel_readings(0);
    const auto t1 = std::chrono::steady_clock::now();
    if (!r.ok()) {
      state.SkipWithError(r.message.c_str());
      break;
    }
    us.push_back(std::chrono::duration<double, std::micro>(t1 - t0).count());
  }
  report(state, us);
}

void BM_RoundTripTcp(benchmark::State& state) {
  testing::TcpListener listener;
  testing::FakeCycler cycler([](const macnet::Request& r, int) { return testing::answer(r); });
  cycler.serve_tcp(listener);
  round_trips(state, listener.uri());
}
BENCHMARK(BM_RoundTripTcp)->Unit(benchmark::kMicrosecond)->Iterations(5000);

void BM_RoundTripPty(benchmark::State& state) {
  testing::PtyPair pty;
  testing::FakeCycler cycler([](const macnet::Request& r, int) { return testing::answer(r); });
  cycler.serve_pty(pty);
  round_trips(state, pty.uri("baud=115200"));
}
BENCHMARK(BM_RoundTripPty)->Unit(benchmark::kMicrosecond)->Iterations(5000);

}  // namespace

BENCHMARK_MAIN();
