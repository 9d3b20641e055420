// hilstand against a MacNet server written independently of its codec, in
// Python (tests/interop/macnet_server.py, standard library only): pretty-printed
// replies over several lines, one fixed id, keys in another order with extra
// keys, integers for floats and the reverse, idle connections closed. The
// server is a real child process on free loopback ports; `hilstand probe` and a
// short real-time `hilstand run` talk to it as to hardware. Skipped, saying
// so, where python3 is not installed.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <iostream>
#include <regex>
#include <sstream>

#include <fmt/format.h>

#include "../e2e/e2e_fixture.h"

namespace hilstand::e2e {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

constexpr int kExitOk = 0;

// python3 on PATH, or empty.
std::string find_python3() {
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path ? path : "");
  std::string dir;
  while (std::getline(dirs, dir, ':')) {
    const fs::path candidate = fs::path(dir.empty() ? "." : dir) / "python3";
    if (::access(candidate.c_str(), X_OK) == 0) return candidate.string();
  }
  return {};
}

// The Python server as a child process, with the addresses it printed.
class PythonMacNet {
 public:
  PythonMacNet(const TempDir& dir, const std::string& python, std::vector<std::string> extra = {}) {
    std::vector<std::string> argv = {python, "-u", source("tests/interop/macnet_server.py"), "--relay", "1:10",
                                     "--relay", "2:5", "--relay", "3:1"};
    argv.insert(argv.end(), extra.begin(), extra.end());
    child_ = std::make_unique<Child>(argv, dir.file("macnet_server.log"));
    const std::regex listening("macnet (tcp://[0-9.]+:[0-9]+) relays (tcp://[0-9.]+:[0-9]+)");
    std::smatch m;
    const auto deadline = Clock::now() + 20s;
    while (Clock::now() < deadline && child_->running()) {
      const std::string out = child_->output();
      if (std::regex_search(out, m, listening)) {
        cycler_uri_ = m[1];
        relay_uri_ = m[2];
        return;
      }
      std::this_thread::sleep_for(20ms);
    }
    ADD_FAILURE() << "the Python MacNet server did not start:\n" << child_->output();
  }
  bool up() const { return !cycler_uri_.empty(); }
  const std::string& cycler_uri() const { return cycler_uri_; }
  std::string output() const { return child_->output(); }
  // Waits until the server's log holds `text` `count` times.
  bool wait_for(const std::string& text, int count, std::chrono::milliseconds timeout) const {
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
      const std::string out = child_->output();
      int n = 0;
      for (auto at = out.find(text); at != std::string::npos; at = out.find(text, at + 1)) ++n;
      if (n >= count) return true;
      std::this_thread::sleep_for(10ms);
    }
    return false;
  }
  // The hardware [stand] of an experiment on this server: its relays 1..3 across channel 1.
  std::string stand() const {
    return "cycler = \"" + cycler_uri_ + "\"\nrelays = \"" + relay_uri_ + "\"\nchannel = 1\n"
           "[[stand.relay]]\nrelay = 1\nresistance = { value = 10, unit = \"ohm\" }\n"
           "[[stand.relay]]\nrelay = 2\nresistance = { value = 5, unit = \"ohm\" }\n"
           "[[stand.relay]]\nrelay = 3\nresistance = { value = 1, unit = \"ohm\" }\n";
  }

 private:
  std::unique_ptr<Child> child_;
  std::string cycler_uri_, relay_uri_;
};

class Interop : public ::testing::Test {
 protected:
  void SetUp() override {
    python_ = find_python3();
    if (python_.empty()) GTEST_SKIP() << "python3 is not on PATH: the interoperability tests need it for their server";
  }
  // 4 s at 10 Hz: 0 A, then 10, 30, 5 and 20 A a second each.
  std::string stepped_profile() {
    std::string csv = "time_s,current_a\n";
    for (int k = 0; k <= 40; ++k) {
      const double a = k == 0 ? 0.0 : k <= 10 ? 10.0 : k <= 20 ? 30.0 : k <= 30 ? 5.0 : 20.0;
      csv += fmt::format("{:.1f},{:.1f}\n", k * 0.1, a);
    }
    return dir_.write("profile.csv", csv);
  }
  std::string experiment(const PythonMacNet& server) {
    ExperimentSpec spec;
    spec.name = "interop";
    spec.stand = server.stand();
    spec.profile_path = stepped_profile();
    spec.watchdog_s = 2.0;  // the server's MacNetDirectModeWD
    return dir_.write("experiment.toml", experiment_toml(spec));
  }

  TempDir dir_;
  std::string python_;
};

TEST_F(Interop, ProbeFindsTheStandReadyAndEveryRelaySwitches) {
  PythonMacNet server(dir_, python_);
  ASSERT_TRUE(server.up());
  Child probe({binary("hilstand"), "probe", experiment(server), "--click-relays"}, dir_.file("probe.log"));
  ASSERT_EQ(probe.wait(60s), kExitOk) << probe.output() << "\nserver:\n" << server.output();
  const std::string out = probe.output();
  std::cout << out;  // the probe's output, for the record
  EXPECT_THAT(out, HasSubstr("answers (1,2): SystemID INTEROP-PY, SystemType 0, 2 test channels, 1 aux boards, 6 aux "
                             "channels"));
  EXPECT_THAT(out, HasSubstr("OK   cycler: channel 1 (MacNet Chan 0): Stat 0 RF1 0 RF2 128, available; 41.000 V, "
                             "0.000 A; the experiment's channel is free"));
  EXPECT_THAT(out, HasSubstr("OK   cycler: channel 2 (MacNet Chan 1): Stat 0"));
  EXPECT_THAT(out, HasSubstr("OK   cycler: pack 1 voltage (aux 1) 20.50 V: plausible"));
  EXPECT_THAT(out, HasSubstr("OK   cycler: pack 2 voltage (aux 2) 20.50 V: plausible"));
  EXPECT_THAT(out, HasSubstr("the pack voltages sum to 41.00 V; channel 1 (MacNet Chan 0) reads 41.00 V (4,7): "
                             "consistent"));
  EXPECT_THAT(out, HasSubstr("OK   cycler: battery current (aux 3) 0.00 A: near 0 at rest"));
  EXPECT_THAT(out, HasSubstr("OK   cycler: safety limits (6,10) programmed and echoed"));
  // 1 ohm across a 41 V string of 2 x 0.025 ohm: 41 / 1.05 = 39.05 V, so 39.05 A.
  EXPECT_THAT(out, HasSubstr("relay 3 (1 ohm) switches: closed, 39.05 A flowed outside the cycler"));
  EXPECT_THAT(out, HasSubstr("relay 1 (10 ohm) switches"));
  EXPECT_THAT(out, HasSubstr("relay 2 (5 ohm) switches"));
  EXPECT_THAT(out, HasSubstr("every relay commanded open at the end"));
  EXPECT_THAT(out, Not(HasSubstr("FAIL")));
  // Every reply came with the server's one id, and none was lost or misread.
  std::smatch m;
  ASSERT_TRUE(std::regex_search(out, m, std::regex("cycler link: ([0-9]+) request\\(s\\), ([0-9]+) repl\\(ies\\) "
                                                   "matched, ([0-9]+) with a foreign id accepted, 0 stale dropped, 0 "
                                                   "bad frame\\(s\\), 0 timeout\\(s\\)")))
      << out;
  EXPECT_EQ(m[1], m[2]);
  EXPECT_EQ(m[2], m[3]);
}

TEST_F(Interop, TheClientReconnectsAfterTheServerClosedAnIdleConnection) {
  PythonMacNet server(dir_, python_, {"--idle-close", "0.3"});
  ASSERT_TRUE(server.up());
  macnet::ClientOptions o;
  o.reply_timeout = 2000ms;
  macnet::MacNetClient client(transport::make_stream(server.cycler_uri()), [] { return Clock::now(); }, o);
  for (int k = 1; k <= 3; ++k) {
    const auto ch = client.channel_readings(0);
    ASSERT_TRUE(ch.ok()) << "call " << k << ": " << ch.message;
    EXPECT_DOUBLE_EQ(ch.value.voltage_v, 41.0);
    ASSERT_TRUE(server.wait_for("closed idle connection", k, 10s)) << server.output();
  }
  EXPECT_EQ(client.counters().closed_by_peer, 2u);
  EXPECT_EQ(client.counters().reconnects, 2u);
  EXPECT_EQ(client.counters().timeouts, 0u);
  EXPECT_EQ(client.counters().foreign_id_replies_accepted, 3u);
}

TEST_F(Interop, AShortRealTimeRunCompletesWithTheServersReadings) {
  PythonMacNet server(dir_, python_);
  ASSERT_TRUE(server.up());
  const std::string db = dir_.file("interop.db");
  auto run = start_hilstand_run(dir_, experiment(server), db, {"--quiet"});
  ASSERT_EQ(run->wait(90s), kExitOk) << run->output() << "\nserver:\n" << server.output();
  std::cout << run->output();
  const auto all = runs(db);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kCompleted) << all[0].reason;
  EXPECT_EQ(all[0].sample_count, 41);  // 4 s at 10 Hz, then the stop's final sample (output off)
  EXPECT_EQ(scalar_double(db, "SELECT cycler_current_a FROM samples ORDER BY time_s DESC LIMIT 1"), 0.0);
  // The server's string: 2 packs of 20.5 V and 0.025 ohm, nothing across it.
  EXPECT_LT(scalar_double(db, "SELECT MAX(ABS(string_voltage_v - (41.0 - 0.05 * cycler_current_a))) FROM samples"),
            1e-3);
  EXPECT_LT(scalar_double(db, "SELECT MAX(ABS(pack1_voltage_v - (20.5 - 0.025 * battery_current_a))) FROM samples"),
            1e-3);
  EXPECT_LT(scalar_double(db, "SELECT MAX(ABS(battery_current_a - cycler_current_a)) FROM samples"), 1e-6);
  // The cycler carried the profile's steps.
  EXPECT_NEAR(scalar_double(db, "SELECT MAX(cycler_current_a) FROM samples"), 30.0, 1e-6);
  EXPECT_NEAR(scalar_double(db, "SELECT MIN(cycler_current_a) FROM samples WHERE time_s > 0.5 AND time_s <= 4.0"), 5.0,
              1e-6);
  // What the server counted: its replies all went out with its one id.
  EXPECT_THAT(server.output(), Not(HasSubstr("Traceback")));
}

}  // namespace
}  // namespace hilstand::e2e
