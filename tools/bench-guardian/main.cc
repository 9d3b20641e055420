// hilstand-bench-guardian: the guardian's kill figure. Starts hilstand-sim in
// real time (as a stand it outlives the controller), then again and again
// `hilstand run` of an experiment with a resistor across the string, SIGKILLed
// at a random moment (before the resistor is connected, while it is, during
// start-up), and watches the simulator's own relays until every one is open.
// Prints: kills, kills with a relay closed at the kill, relays found closed
// 0.5 s after the kill (the target is 0), and the times to open.
//   build/bin/hilstand-bench-guardian [--kills N] [--seed S] [--build DIR] [--serial-board]
// --serial-board: the simulator's relay board on a pseudo-terminal (a serial
// line), so the guardian is its one client and the controller switches it
// through the guardian (drivers/guard/README.md).
// Not a test: a kill takes seconds of real time (about 3 s each).

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include "macnet/client.h"
#include "process/sim_process.h"
#include "transport/byte_stream.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

std::string experiment(const std::string& src, const hilstand::SimProcess& sim, const std::string& profile) {
  const std::string pack = src + "/profiles/batteries/edge540-pack.toml";
  return "[experiment]\nname = \"guardian-bench\"\nseed = 11\n[stand]\ncycler = \"" + sim.addresses().cycler.front() +
         "\"\nrelays = \"" + sim.addresses().relay.front() +
         "\"\nchannel = 1\n"
         "[[stand.relay]]\nrelay = 1\nresistance = { value = 10, unit = \"ohm\" }\n"
         "[[stand.relay]]\nrelay = 2\nresistance = { value = 5, unit = \"ohm\" }\n"
         "[[stand.relay]]\nrelay = 3\nresistance = { value = 1, unit = \"ohm\" }\n"
         "[battery]\ninitial_soc = 1.0\n[[battery.pack]]\nfile = \"" + pack + "\"\n[[battery.pack]]\nfile = \"" + pack +
         "\"\n[profile]\ncurrent = \"" + profile + "\"\n[flight_plan]\nfile = \"" + src +
         "/profiles/flightplans/edge540-sample.toml\"\n"
         "[[parasitic]]\nat = { value = 0.5, unit = \"s\" }\nresistance = { value = 5, unit = \"ohm\" }\n"
         "[safety]\npack_min_voltage = { value = 17, unit = \"V\" }\npack_max_voltage = { value = 21.25, unit = \"V\" }\n"
         "max_discharge_current = { value = 100, unit = \"A\" }\nmax_charge_current = { value = 0, unit = \"A\" }\n"
         "watchdog = { value = 2, unit = \"s\" }\n"
         "[prognoser]\nprediction_interval = { value = 30, unit = \"s\" }\nload_bound_fraction = 0.3\n"
         "detection_threshold = { value = 0.5, unit = \"A\" }\n";
}

pid_t spawn(const std::vector<std::string>& args, const std::string& log) {
  std::fflush(stdout);  // else the child's freopen would write what is buffered a second time
  const pid_t pid = fork();
  if (pid == 0) {
    std::vector<char*> argv;
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    FILE* f = std::freopen(log.c_str(), "a", stdout);
    (void)f;
    ::dup2(STDOUT_FILENO, STDERR_FILENO);
    ::execv(argv[0], argv.data());
    _exit(127);
  }
  return pid;
}

}  // namespace

int main(int argc, char** argv) {
  int kills = 100;
  unsigned seed = 1;
  std::string build = HILSTAND_BINARY_DIR;
  std::string src = HILSTAND_SOURCE_DIR;
  CLI::App app("The guardian's kill figure: hilstand run SIGKILLed at random moments with a resistor connected");
  app.add_option("--kills", kills, "How many times to kill the controller (default 100)");
  app.add_option("--seed", seed, "Seed of the kill moments");
  app.add_option("--build", build, "The build directory (its bin/hilstand, hilstand-sim, hilstand-guard)");
  bool serial_board = false;
  app.add_flag("--serial-board", serial_board,
               "The relay board on a serial line (a pseudo-terminal): the guardian its one client");
  CLI11_PARSE(app, argc, argv);

  const fs::path work = fs::temp_directory_path() / fmt::format("hilstand-bench-guardian-{}", ::getpid());
  fs::create_directories(work);
  ::setenv("HILSTAND_STATE_DIR", (work / "state").c_str(), 1);  // never the user's unsafe-stand markers
  // The shipped rig; its battery paths are relative to it.
  std::vector<std::string> sim_args = {"--rig", src + "/profiles/rigs/edge540-stand.toml", "--listen", "127.0.0.1:0"};
  if (!serial_board) sim_args.insert(sim_args.end(), {"--relay-listen", "127.0.0.1:0"});  // else a pseudo-terminal
  hilstand::SimProcess sim(build + "/bin/hilstand-sim", sim_args);
  fmt::print("relay board: {}\n", sim.addresses().relay.front());
  hilstand::macnet::ClientOptions co;
  co.reply_timeout = 1000ms;
  hilstand::macnet::MacNetClient client(hilstand::transport::make_stream(sim.addresses().cycler.front()),
                                        [] { return Clock::now(); }, co);
  auto closed_relays = [&]() {
    int closed = 0;
    const auto st = client.call("hilstand.sim", hilstand::macnet::Json::object());
    if (!st.ok()) return -1;
    for (const auto& r : st.value["Relays"]) {
      if (r["Closed"].get<bool>() || r["Commanded"].get<bool>()) ++closed;
    }
    return closed;
  };
  {
    std::ofstream p(work / "profile.csv");
    p << "time_s,current_a\n";
    for (int k = 0; k <= 300; ++k) p << k * 0.1 << "," << (k == 0 ? 0.0 : 15.0) << "\n";
  }
  {
    std::ofstream e(work / "experiment.toml");
    e << experiment(src, sim, (work / "profile.csv").string());
  }
  const std::string db = (work / "results.db").string();
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> when_s(0.3, 3.5);  // after the start; the resistor goes on at 0.5 s of run time
  int with_relay = 0, late = 0, failed_to_open = 0;
  std::vector<double> open_ms;
  for (int i = 0; i < kills; ++i) {
    const auto started = Clock::now();
    const pid_t run = spawn({build + "/bin/hilstand", "run", (work / "experiment.toml").string(), "--db", db, "--quiet"},
                            (work / "hilstand.log").string());
    const auto kill_at = started + std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(when_s(rng)));
    std::this_thread::sleep_until(kill_at);
    const int closed_before = closed_relays();
    ::kill(run, SIGKILL);
    const auto killed = Clock::now();
    int closed = closed_before;
    double took_ms = 0;
    while (closed != 0 && Clock::now() - killed < 3s) {
      closed = closed_relays();
      took_ms = std::chrono::duration<double, std::milli>(Clock::now() - killed).count();
    }
    int status = 0;
    ::waitpid(run, &status, 0);
    if (closed_before > 0) {
      ++with_relay;
      open_ms.push_back(took_ms);
      if (took_ms > 500 || closed != 0) ++late;
      if (closed != 0) ++failed_to_open;
    }
    // The guardian suspends the channel; let it settle before the next run
    // prepares it (the guardian exits once it has acted).
    std::this_thread::sleep_for(300ms);
    fmt::print(stderr, "kill {:3}: at {:.2f} s, relays closed at the kill {}, open after {:.1f} ms{}\n", i + 1,
               std::chrono::duration<double>(killed - started).count(), closed_before, took_ms,
               closed != 0 ? " STILL CLOSED" : "");
  }
  std::sort(open_ms.begin(), open_ms.end());
  fmt::print("kills: {}\n", kills);
  fmt::print("kills with a relay closed at the kill: {}\n", with_relay);
  fmt::print("relays found closed 0.5 s after the kill: {} (still closed after 3 s: {})\n", late, failed_to_open);
  if (!open_ms.empty()) {
    fmt::print("time to open (kill to the simulator showing every relay open, polled): median {:.1f} ms, largest {:.1f} ms\n",
               open_ms[open_ms.size() / 2], open_ms.back());
  }
  std::error_code ec;
  fs::remove_all(work, ec);
  return late == 0 ? 0 : 1;
}
