#pragma once
// Helpers for the integration tests: start build/bin/hilstand-sim on a free
// loopback port, talk to it with the real MacNet client over a real socket or
// pseudo-terminal, and write small rig files for one test.

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include "macnet/client.h"
#include "process/sim_process.h"
#include "relay/relay_codec.h"
#include "transport/byte_stream.h"

namespace hilstand::simtest {

using namespace std::chrono_literals;
using macnet::Json;

inline std::string sim_binary() { return std::string(HILSTAND_BINARY_DIR) + "/bin/hilstand-sim"; }
inline std::string source_path(const std::string& rel) { return std::string(HILSTAND_SOURCE_DIR) + "/" + rel; }
inline std::string stand_rig() { return source_path("profiles/rigs/edge540-stand.toml"); }

// A rig file in a fresh temporary directory; its battery paths point into profiles/.
inline std::string write_rig(const std::string& name, const std::string& text) {
  const auto dir = std::filesystem::temp_directory_path() / ("hilstand-sim-test-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const auto path = dir / name;
  std::ofstream(path) << text;
  return path.string();
}

// One channel, two Edge-540T packs, the paper's 10/5/1 ohm bank, no noise
// unless asked; `extra` is appended (faults, [noise]).
inline std::string one_channel_rig(double initial_soc, double watchdog_s, const std::string& extra = "") {
  const std::string battery = source_path("profiles/batteries/edge540-pack.toml");
  return "[rig]\nseed = 7\nwatchdog = { value = " + std::to_string(watchdog_s) +
         ", unit = \"s\" }\n"
         "[[channel]]\ninitial_soc = " +
         std::to_string(initial_soc) +
         "\n"
         "[[channel.pack]]\nbattery = \"" +
         battery +
         "\"\nq_max_deviation = 0.01\nmin_voltage = { value = 17, unit = \"V\" }\n"
         "[[channel.pack]]\nbattery = \"" +
         battery +
         "\"\nq_max_deviation = -0.015\nR_s_deviation = 0.08\nmin_voltage = { value = 17, unit = \"V\" }\n"
         "[[channel.relay]]\nrelay = 1\nresistance = { value = 10, unit = \"ohm\" }\n"
         "[[channel.relay]]\nrelay = 2\nresistance = { value = 5, unit = \"ohm\" }\n"
         "[[channel.relay]]\nrelay = 3\nresistance = { value = 1, unit = \"ohm\" }\n" +
         extra;
}

inline std::unique_ptr<SimProcess> start_sim(const std::string& rig, std::vector<std::string> extra = {}) {
  std::vector<std::string> args = {"--rig", rig, "--listen", "127.0.0.1:0"};
  args.insert(args.end(), extra.begin(), extra.end());
  return std::make_unique<SimProcess>(sim_binary(), args, std::chrono::seconds(10));
}

// The client's throttle clock, moved with the simulator's virtual time.
struct VirtualClock {
  macnet::TimePoint t{std::chrono::seconds(1000)};
  macnet::NowFn fn() {
    return [this] { return t; };
  }
};

inline macnet::ClientOptions test_options(std::chrono::milliseconds timeout = 1000ms) {
  macnet::ClientOptions o;
  o.reply_timeout = timeout;
  o.reconnect.max_attempts = 5;
  o.reconnect.first_wait = 50ms;
  o.reconnect.connect_timeout = 500ms;
  return o;
}

// A client plus the virtual clock it throttles on.
struct Session {
  VirtualClock clock;
  std::unique_ptr<macnet::MacNetClient> client;

  explicit Session(const std::string& uri, macnet::ClientOptions options = test_options())
      : client(std::make_unique<macnet::MacNetClient>(transport::make_stream(uri), clock.fn(), options)) {}

  macnet::MacNetClient* operator->() { return client.get(); }

  // Advances the simulator's virtual time and the client's clock together;
  // returns the simulator's state (true SOC, relays).
  Json advance(double dt_s) {
    auto r = client->call("hilstand.sim", {{"Advance_s", dt_s}});
    EXPECT_TRUE(r.ok()) << r.message;
    clock.t += std::chrono::duration_cast<std::chrono::steady_clock::duration>(std::chrono::duration<double>(dt_s));
    return r.value;
  }
  Json state() { return client->call("hilstand.sim", Json::object()).value; }
  Json fault(const Json& f) {
    auto r = client->call("hilstand.sim", {{"Fault", f}});
    EXPECT_TRUE(r.ok()) << r.message;
    return r.value;
  }
  // The relay board is a second link: wait until the simulator has acted on it.
  bool wait_relay(int relay, bool closed) {
    const auto deadline = std::chrono::steady_clock::now() + 2s;
    while (std::chrono::steady_clock::now() < deadline) {
      const Json st = state();  // named: a range-for over state()["Relays"] would dangle
      for (const auto& r : st["Relays"]) {
        if (r["Relay"] == relay && r["Commanded"] == closed) return true;
      }
      std::this_thread::sleep_for(5ms);
    }
    return false;
  }
  void start_discharge(int chan, double current_a) {
    macnet::DirectModeStart s;
    s.test_name = "sim-test";
    s.current_a = current_a;
    s.mode = macnet::ChannelMode::kDischarge;
    auto r = client->start_direct_mode(chan, s);
    ASSERT_TRUE(r.ok()) << r.message;
  }
  macnet::CallResult<int> set_current(int chan, double current_a) {
    macnet::SetPoint sp;
    sp.current_a = current_a;
    sp.mode = macnet::ChannelMode::kDischarge;
    return client->set_direct_output(chan, sp);
  }
};

// Through a stall injected just now for `stall`: the first call times out, every
// call in the stall times out, the first after it is answered.
inline void expect_timeouts_through_a_stall(Session& s, std::chrono::milliseconds stall) {
  const auto stalled = std::chrono::steady_clock::now();
  EXPECT_EQ(s->system_info().status, macnet::CallStatus::kTimeout);
  auto again = s->system_info();
  while (!again.ok() && std::chrono::steady_clock::now() - stalled < 10s) {
    EXPECT_EQ(again.status, macnet::CallStatus::kTimeout) << again.message;
    again = s->system_info();
  }
  EXPECT_TRUE(again.ok()) << again.message;
  EXPECT_GE(std::chrono::steady_clock::now() - stalled, stall);  // not during the stall
}

// The relay board, spoken to with the real codec over the simulator's pty (or TCP).
class RelayLink {
 public:
  explicit RelayLink(const std::string& uri) : stream_(transport::make_stream(uri)) {
    auto r = stream_->connect(1000ms);
    EXPECT_TRUE(r.ok()) << r.message;
  }
  void set(int relay, bool closed) {
    auto r = stream_->write(relay::encode_relay_command({relay, closed}), 1000ms);
    EXPECT_TRUE(r.ok()) << r.message;
  }

 private:
  std::unique_ptr<transport::ByteStream> stream_;
};

}  // namespace hilstand::simtest
