#pragma once
// End-to-end helpers: the real build/bin/hilstand and build/bin/hilstand-sim
// as child processes, on loopback sockets, with SQLite files in a temp dir.
// A test that must see the stand afterwards starts hilstand-sim itself (real
// time) and points the experiment at it as hardware; the MacNet client here
// is a second connection that watches the channel and relays.

#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "support/child.h"
#include "support/paths.h"
#include "support/temp_dir.h"

#include "macnet/client.h"
#include "process/sim_process.h"
#include "store/results_reader.h"
#include "transport/byte_stream.h"

namespace hilstand::e2e {

using namespace std::chrono_literals;
namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

using testing::binary;
using testing::Child;
using testing::ChildOptions;
using testing::read_text;
using testing::source;
using testing::TempDir;

// `hilstand run FILE --db DB extra...`
inline std::unique_ptr<Child> start_hilstand_run(const TempDir& dir, const std::string& file, const std::string& db,
                                                 std::vector<std::string> extra = {}, Child::Options options = {},
                                                 const std::string& log_name = "hilstand.log") {
  std::vector<std::string> argv = {binary("hilstand"), "run", file, "--db", db};
  argv.insert(argv.end(), extra.begin(), extra.end());
  return std::make_unique<Child>(argv, dir.file(log_name), options);
}

// The text of a shipped rig file (profiles/rigs/NAME) with its battery paths
// made absolute, to be written elsewhere.
inline std::string shipped_rig_text(const std::string& name) {
  const std::string text = read_text(source("profiles/rigs/" + name));
  return std::regex_replace(text, std::regex("\"\\.\\./batteries/"),
                            std::string("\"") + source("profiles/batteries/"));  // not "" + string&&: GCC 12 -Wrestrict at -O3
}

// The shipped Edge-540 stand with the given watchdog, for a simulator started by the test.
inline std::string rig_with_watchdog(const TempDir& dir, double watchdog_s) {
  std::string text = shipped_rig_text("edge540-stand.toml");
  text = std::regex_replace(text, std::regex("watchdog = \\{ value = [0-9.]+"),
                            "watchdog = { value = " + std::to_string(watchdog_s));
  return dir.write("rig.toml", text);
}

// A profile CSV of `duration_s` at 10 Hz: 0 A at t = 0, then `current_a`.
inline std::string constant_profile(const TempDir& dir, double duration_s, double current_a) {
  std::string csv = "time_s,current_a\n";
  const long n = std::lround(duration_s / 0.1);
  for (long k = 0; k <= n; ++k) csv += std::to_string(k * 0.1) + "," + std::to_string(k == 0 ? 0.0 : current_a) + "\n";
  return dir.write("profile.csv", csv);
}

// The first `duration_s` of the paper's sample flight.
inline std::string first_seconds_of_flight(const TempDir& dir, double duration_s) {
  std::ifstream in(source("profiles/currents/edge540-sample-b12.csv"));
  std::string line, csv;
  std::getline(in, line);
  csv = line + "\n";
  while (std::getline(in, line)) {
    if (std::stod(line.substr(0, line.find(','))) > duration_s + 1e-6) break;
    csv += line + "\n";
  }
  return dir.write("flight.csv", csv);
}

struct ExperimentSpec {
  std::string name = "e2e";
  std::string stand;  // the [stand] table's body
  std::string profile_path;
  std::vector<std::pair<double, double>> parasitic;  // (at_s, resistance_ohm)
  double watchdog_s = 1.0;
  std::string extra;  // appended as written
  std::string profile_mode;  // [profile] mode, when set ("direct" or "waveform")
  std::string safety_extra;  // appended to [safety], e.g. on_controller_loss
};

// A hardware-style [stand] for a simulator the test started: its URIs and the
// Edge-540 rig's channel-1 relay bank (1: 10 ohm, 2: 5 ohm, 3: 1 ohm).
inline std::string hardware_stand(const SimProcess& sim) {
  return "cycler = \"" + sim.addresses().cycler.front() + "\"\nrelays = \"" + sim.addresses().relay.front() +
         "\"\nchannel = 1\n"
         "[[stand.relay]]\nrelay = 1\nresistance = { value = 10, unit = \"ohm\" }\n"
         "[[stand.relay]]\nrelay = 2\nresistance = { value = 5, unit = \"ohm\" }\n"
         "[[stand.relay]]\nrelay = 3\nresistance = { value = 1, unit = \"ohm\" }\n";
}

inline std::string experiment_toml(const ExperimentSpec& s) {
  const std::string pack = source("profiles/batteries/edge540-pack.toml");
  std::string t = "[experiment]\nname = \"" + s.name + "\"\nseed = 11\n[stand]\n" + s.stand +
                  "[battery]\ninitial_soc = 1.0\n"
                  "[[battery.pack]]\nfile = \"" + pack + "\"\n[[battery.pack]]\nfile = \"" + pack + "\"\n" +
                  "[profile]\ncurrent = \"" + s.profile_path + "\"\n" +
                  (s.profile_mode.empty() ? std::string() : "mode = \"" + s.profile_mode + "\"\n") +
                  "[flight_plan]\nfile = \"" + source("profiles/flightplans/edge540-sample.toml") + "\"\n";
  for (const auto& [at_s, ohm] : s.parasitic) {
    t += "[[parasitic]]\nat = { value = " + std::to_string(at_s) + ", unit = \"s\" }\nresistance = { value = " +
         std::to_string(ohm) + ", unit = \"ohm\" }\n";
  }
  t += "[safety]\npack_min_voltage = { value = 17, unit = \"V\" }\npack_max_voltage = { value = 21.25, unit = \"V\" }\n"
       "max_discharge_current = { value = 100, unit = \"A\" }\nmax_charge_current = { value = 0, unit = \"A\" }\n"
       "watchdog = { value = " + std::to_string(s.watchdog_s) + ", unit = \"s\" }\n" + s.safety_extra +
       "[prognoser]\nprediction_interval = { value = 30, unit = \"s\" }\nload_bound_fraction = 0.3\n"
       "detection_threshold = { value = 0.5, unit = \"A\" }\n" + s.extra;
  return t;
}

// hilstand-sim started by the test in real time, and a second MacNet
// connection that watches what the controller left on it.
class SimStand {
 public:
  // `extra`: more hilstand-sim options (e.g. --maccor-dir DIR). The relay
  // board is on TCP loopback, or with `relay_on_serial` on a pseudo-terminal
  // (a serial line, which takes one client).
  explicit SimStand(const std::string& rig, const std::vector<std::string>& extra = {}, bool relay_on_serial = false)
      : sim_(binary("hilstand-sim"),
             with(extra, relay_on_serial ? std::vector<std::string>{"--rig", rig, "--listen", "127.0.0.1:0"}
                                         : std::vector<std::string>{"--rig", rig, "--listen", "127.0.0.1:0",
                                                                    "--relay-listen", "127.0.0.1:0"})) {
    macnet::ClientOptions o;
    o.reply_timeout = 1000ms;
    o.reconnect.max_attempts = 8;  // a dropped link (fault injection) drops this one too
    o.reconnect.first_wait = 50ms;
    o.reconnect.connect_timeout = 500ms;
    client_ = std::make_unique<macnet::MacNetClient>(transport::make_stream(cycler_uri()),
                                                     [] { return Clock::now(); }, o);
  }

  const SimProcess& process() const { return sim_; }
  std::string cycler_uri() const { return sim_.addresses().cycler.front(); }

  macnet::ChannelReadings channel() {
    auto r = client_->channel_readings(0);
    EXPECT_TRUE(r.ok()) << r.message;
    return r.value;
  }
  macnet::Json state() {
    auto r = client_->call("hilstand.sim", macnet::Json::object());
    EXPECT_TRUE(r.ok()) << r.message;
    return r.value;
  }
  void fault(const macnet::Json& f) {
    auto r = client_->call("hilstand.sim", {{"Fault", f}});
    // A drop closes this connection too, before its reply.
    if (f.value("Kind", "") != "drop") {
      EXPECT_TRUE(r.ok()) << r.message;
    }
  }
  double load_current_a() {
    const auto st = state();
    return st["Channels"][0]["LoadCurrent_A"].get<double>();
  }
  // Relays the simulator holds closed or commanded closed.
  std::vector<int> relays_not_open() {
    std::vector<int> closed;
    const auto st = state();
    for (const auto& r : st["Relays"]) {
      if (r["Closed"].get<bool>() || r["Commanded"].get<bool>()) closed.push_back(r["Relay"].get<int>());
    }
    return closed;
  }
  bool relay_commanded(int relay) {
    const auto st = state();
    for (const auto& r : st["Relays"]) {
      if (r["Relay"] == relay) return r["Commanded"].get<bool>();
    }
    return false;
  }
  // Polls the channel until `pred` holds; false after `timeout`.
  template <class Pred>
  bool wait_channel(Pred pred, std::chrono::milliseconds timeout, macnet::ChannelReadings* last = nullptr) {
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
      const auto ch = channel();
      if (last) *last = ch;
      if (pred(ch)) return true;
      std::this_thread::sleep_for(10ms);
    }
    return false;
  }

 private:
  static std::vector<std::string> with(const std::vector<std::string>& extra, std::vector<std::string> args) {
    args.insert(args.end(), extra.begin(), extra.end());
    return args;
  }
  SimProcess sim_;
  std::unique_ptr<macnet::MacNetClient> client_;
};

// Helpers on the results database.
inline std::vector<store::RunSummary> runs(const std::string& db) { return store::ResultsReader(db).list_runs(); }

inline std::vector<std::string> event_kinds(const std::string& db, std::int64_t run_id) {
  const auto r = store::ResultsReader(db).query("SELECT kind FROM events WHERE run_id = " + std::to_string(run_id) +
                                                " ORDER BY time_s, rowid");
  std::vector<std::string> kinds;
  for (const auto& row : r.rows) kinds.push_back(std::get<std::string>(row[0]));
  return kinds;
}

inline double scalar_double(const std::string& db, const std::string& sql) {
  const auto r = store::ResultsReader(db).query(sql);
  if (r.rows.empty() || r.rows[0].empty()) return std::nan("");
  const auto& v = r.rows[0][0];
  if (const auto* d = std::get_if<double>(&v)) return *d;
  if (const auto* i = std::get_if<std::int64_t>(&v)) return static_cast<double>(*i);
  return std::nan("");
}

}  // namespace hilstand::e2e
