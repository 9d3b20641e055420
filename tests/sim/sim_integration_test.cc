// hilstand-sim as a process, spoken to with the real MacNet client over real
// loopback sockets and real pseudo-terminals.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <thread>

#include "sim_fixture.h"
#include "support/proc_stat.h"

namespace hilstand::simtest {
namespace {

using ::testing::HasSubstr;
using macnet::CallStatus;

constexpr double kNoiseSigmas = 6;  // a reading further than this from the truth is a bug, not noise

TEST(SimRig, DirectModeAt10HzInVirtualTimeFollowsTheSetPoints) {
  auto sim = start_sim(stand_rig(), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  s.start_discharge(0, 10.0);
  double expected_ah = 0;
  double last_current_a = 10.0;
  double first_voltage_v = 0, last_voltage_v = 0;
  for (int k = 1; k <= 100; ++k) {
    s.advance(0.1);
    expected_ah += last_current_a * 0.1 / 3600.0;
    const double set_a = 20.0 + 10.0 * std::sin(k * 0.1);
    ASSERT_TRUE(s.set_current(0, set_a).ok()) << "step " << k;
    last_current_a = set_a;
    auto rd = s->channel_readings(0);
    ASSERT_TRUE(rd.ok()) << rd.message;
    EXPECT_EQ(rd.value.stat, 2);
    EXPECT_EQ(rd.value.rf1, 2);  // discharge
    EXPECT_NEAR(rd.value.test_time_s, 0.1 * k, 1e-9);
    if (k == 1) first_voltage_v = rd.value.voltage_v;
    last_voltage_v = rd.value.voltage_v;
  }
  s.advance(0.1);
  expected_ah += last_current_a * 0.1 / 3600.0;
  auto rd = s->channel_readings(0);
  ASSERT_TRUE(rd.ok());
  // Current reads the last set point (Maccor sign: discharge negative), within the 5 mA noise.
  EXPECT_NEAR(rd.value.current_a, -last_current_a, kNoiseSigmas * 0.005);
  EXPECT_NEAR(rd.value.capacity_ah, expected_ah, 1e-9);
  EXPECT_LT(last_voltage_v, first_voltage_v - 0.1);  // the string discharges
  EXPECT_EQ(s->counters().too_fast_rejections, 0u);
}

// Runs a short session and returns every reading it got.
std::vector<double> readings_of_a_session(const std::vector<std::string>& args) {
  auto sim = start_sim(stand_rig(), args);
  Session s(sim->addresses().cycler.at(0));
  s.start_discharge(0, 25.0);
  std::vector<double> out;
  for (int k = 0; k < 20; ++k) {
    s.advance(0.1);
    auto rd = s->channel_readings(0);
    auto aux = s->aux_readings(0);
    EXPECT_TRUE(rd.ok() && aux.ok());
    out.push_back(rd.value.current_a);
    out.push_back(rd.value.voltage_v);
    out.insert(out.end(), aux.value.values.begin(), aux.value.values.end());
  }
  return out;
}

TEST(SimRig, SameSeedGivesIdenticalReadingsAndAnotherSeedDoesNot) {
  const auto a = readings_of_a_session({"--virtual-time"});
  const auto b = readings_of_a_session({"--virtual-time"});
  const auto c = readings_of_a_session({"--virtual-time", "--seed", "12345"});
  ASSERT_EQ(a.size(), 20u * 5u);
  EXPECT_EQ(a, b);  // bit for bit
  EXPECT_NE(a, c);
}

TEST(SimRig, SetPointWithin100msIsRejectedWithResult3AndChangesNothing) {
  auto sim = start_sim(write_rig("throttle.toml", one_channel_rig(1.0, 2.0)), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  s.start_discharge(0, 10.0);
  s.advance(0.1);
  ASSERT_TRUE(s.set_current(0, 20.0).ok());
  // The client's clock says 100 ms passed, the cycler's does not: the cycler refuses.
  s.clock.t += 100ms;
  auto r = s.set_current(0, 30.0);
  EXPECT_EQ(r.status, CallStatus::kTooFast);
  EXPECT_EQ(r.result_code, 3);
  EXPECT_EQ(s->counters().too_fast_rejections, 1u);
  EXPECT_DOUBLE_EQ(s.state()["Channels"][0]["LoadCurrent_A"].get<double>(), 20.0);
  // Raw, without the client's own pacing: two set points in a row.
  s.advance(0.1);
  auto first = s->macnet(6, 8, 0, {{"Current", 5.0}, {"ChMode", "D"}});
  auto second = s->macnet(6, 8, 0, {{"Current", 6.0}, {"ChMode", "D"}});
  EXPECT_TRUE(first.ok()) << first.message;
  EXPECT_EQ(second.result_code, 3);
  EXPECT_DOUBLE_EQ(s.state()["Channels"][0]["LoadCurrent_A"].get<double>(), 5.0);
}

TEST(SimRig, WatchdogSuspendsAChannelWhoseClientGoesQuiet) {
  auto sim = start_sim(write_rig("watchdog.toml", one_channel_rig(1.0, 2.0)), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  s.start_discharge(0, 20.0);
  s.advance(1.9);
  ASSERT_TRUE(s.set_current(0, 20.0).ok());
  s.advance(1.9);  // 3.8 s since the start, 1.9 s since the last set point
  EXPECT_EQ(s->channel_readings(0).value.stat, 2);
  const Json before = s.advance(2.1);  // quiet for 2.1 s > 2 s
  auto rd = s->channel_readings(0);
  ASSERT_TRUE(rd.ok());
  EXPECT_EQ(rd.value.stat, 3);    // suspended
  EXPECT_EQ(rd.value.rf1, 30);    // suspended
  EXPECT_EQ(rd.value.rf2, 194);   // timeout fault
  EXPECT_EQ(rd.value.current_a, 0.0);
  // The battery is left alone: SOC no longer falls (beyond self-discharge).
  const double soc_before = before["Channels"][0]["Soc"][0].get<double>();
  const double soc_after = s.advance(10.0)["Channels"][0]["Soc"][0].get<double>();
  EXPECT_NEAR(soc_after, soc_before, 1e-5);
  // Resume restores the set point.
  EXPECT_TRUE(s->resume(0).ok());
  EXPECT_EQ(s->channel_readings(0).value.stat, 2);
}

TEST(SimRig, WatchdogRunsOnTheWallClockInRealTime) {
  auto sim = start_sim(write_rig("watchdog-rt.toml", one_channel_rig(1.0, 0.3)));
  Session s(sim->addresses().cycler.at(0));
  const auto started = std::chrono::steady_clock::now();  // before the last set point
  s.start_discharge(0, 20.0);
  EXPECT_EQ(s->channel_readings(0).value.stat, 2);
  // No more set points: the 0.3 s watchdog suspends the channel on its own.
  // Readings do not feed it (only set points do), so poll until it has.
  macnet::CallResult<macnet::ChannelReadings> rd;
  for (const auto deadline = started + 10s; std::chrono::steady_clock::now() < deadline;) {
    rd = s->channel_readings(0);
    ASSERT_TRUE(rd.ok()) << rd.message;
    if (rd.value.stat != 2) break;
  }
  EXPECT_GE(std::chrono::steady_clock::now() - started, 300ms);  // not before the watchdog's time
  EXPECT_EQ(rd.value.stat, 3);
  EXPECT_EQ(rd.value.rf2, 194);
}

TEST(SimRig, EndsTheTestWhenAPackFallsBelowItsAuxMinimum) {
  auto sim = start_sim(write_rig("aux-limit.toml", one_channel_rig(0.3, 0.0)), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  macnet::SafetyLimits limits{50.0, 20.0, 10.0, 60.0, 3000.0, 3000.0};
  ASSERT_TRUE(s->set_safety_limits(0, limits).ok());
  s.start_discharge(0, 20.0);
  int steps = 0;
  Json state;  // the true state right after the step that ended the test
  while (s->channel_readings(0).value.stat == 2 && steps < 20000) {
    state = s.advance(0.1);
    ++steps;
  }
  auto rd = s->channel_readings(0);
  EXPECT_EQ(rd.value.stat, 4);    // completed
  EXPECT_EQ(rd.value.rf1, 31);
  EXPECT_EQ(rd.value.rf2, 157);   // aux voltage
  EXPECT_GT(steps, 100);          // it ran a while first
  // The weaker pack (less q_max, more R_s) is the one that reached 17 V.
  const auto v = state["Channels"][0]["PackVoltage_V"];
  EXPECT_LT(v[1].get<double>(), 17.0);
  EXPECT_GT(v[0].get<double>(), v[1].get<double>());
  EXPECT_EQ(state["Channels"][0]["LoadCurrent_A"].get<double>(), 0.0);  // output off
  // A stopped test ignores set points.
  s.advance(0.1);
  EXPECT_EQ(s.set_current(0, 20.0).result_code, 2);
}

TEST(SimRig, EndsTheTestOnTheStringVoltageSafetyLimit) {
  auto sim = start_sim(write_rig("v-limit.toml", one_channel_rig(0.5, 0.0)), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  macnet::SafetyLimits limits{50.0, 37.0, 10.0, 60.0, 3000.0, 3000.0};
  auto took = s->set_safety_limits(0, limits);
  ASSERT_TRUE(took.ok()) << took.message;
  EXPECT_DOUBLE_EQ(took.value.v_safe_min_v, 37.0);  // echoed
  s.start_discharge(0, 30.0);
  for (int k = 0; k < 600 && s->channel_readings(0).value.stat == 2; ++k) s.advance(1.0);
  auto rd = s->channel_readings(0);
  EXPECT_EQ(rd.value.stat, 4);
  EXPECT_EQ(rd.value.rf2, 197);  // voltage safety
  EXPECT_LT(rd.value.voltage_v, 37.5);
}

TEST(SimRig, ClosingRelaysAddsVOverRToTheMeasuredBatteryCurrent) {
  auto sim = start_sim(write_rig("relays.toml", one_channel_rig(0.9, 0.0)), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  RelayLink relays(sim->addresses().relay.at(0));
  s.start_discharge(0, 10.0);
  auto measure = [&] {
    s.advance(0.1);
    auto rd = s->channel_readings(0);
    auto aux = s->aux_readings(0);
    EXPECT_TRUE(rd.ok() && aux.ok());
    EXPECT_EQ(aux.value.values.size(), 3u);  // pack 1 V, pack 2 V, battery current
    return std::pair{rd.value.voltage_v, aux.value.values.back()};
  };
  auto [v0, i0] = measure();
  EXPECT_NEAR(i0, 10.0, 1e-9);
  relays.set(3, true);  // 1 ohm
  ASSERT_TRUE(s.wait_relay(3, true));
  auto [v1, i1] = measure();
  EXPECT_NEAR(i1 - 10.0, v1 / 1.0, 1e-9);
  EXPECT_GT(i1 - 10.0, 35.0);  // about 40 A through 1 ohm
  relays.set(1, true);  // 10 ohm in parallel
  ASSERT_TRUE(s.wait_relay(1, true));
  auto [v2, i2] = measure();
  EXPECT_NEAR(i2 - 10.0, v2 / 1.0 + v2 / 10.0, 1e-9);
  relays.set(1, false);
  relays.set(3, false);
  ASSERT_TRUE(s.wait_relay(1, false) && s.wait_relay(3, false));
  auto [v3, i3] = measure();
  EXPECT_NEAR(i3, 10.0, 1e-9);
  // The cycler's own current never includes the parasitic load.
  EXPECT_NEAR(s->channel_readings(0).value.current_a, -10.0, 1e-9);
  (void)v0;
  (void)v3;
}

TEST(SimRig, AStuckRelayIgnoresItsCommands) {
  auto sim = start_sim(write_rig("stuck.toml", one_channel_rig(0.9, 0.0)), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  RelayLink relays(sim->addresses().relay.at(0));
  s.fault({{"Kind", "stick_relay"}, {"Relay", 3}, {"State", "open"}});
  s.start_discharge(0, 10.0);
  relays.set(3, true);
  ASSERT_TRUE(s.wait_relay(3, true));
  s.advance(0.1);
  EXPECT_NEAR(s->aux_readings(0).value.values.back(), 10.0, 1e-9);
  const Json relay3 = s.state()["Relays"][2];
  EXPECT_EQ(relay3["Commanded"], true);
  EXPECT_EQ(relay3["Closed"], false);
}

TEST(SimRig, TwoChannelsAreIndependent) {
  auto sim = start_sim(stand_rig(), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  RelayLink relays(sim->addresses().relay.at(0));
  s.start_discharge(0, 30.0);
  relays.set(3, true);  // channel 0's 1 ohm
  ASSERT_TRUE(s.wait_relay(3, true));
  for (int k = 0; k < 50; ++k) {
    s.advance(0.1);
    ASSERT_TRUE(s.set_current(0, 30.0).ok());
  }
  const Json st = s.state();
  const auto ch0 = st["Channels"][0], ch1 = st["Channels"][1];
  EXPECT_LT(ch0["Soc"][0].get<double>(), 0.99);
  EXPECT_GT(ch1["Soc"][0].get<double>(), 0.99999);  // only self-discharge
  EXPECT_EQ(s->channel_readings(1).value.stat, 0);
  EXPECT_NEAR(s->aux_readings(1).value.values.back(), 0.0, kNoiseSigmas * 0.010);
  EXPECT_EQ(ch1["ParasiticResistance_ohm"], nullptr);
  // Channel 1 starts its own test; channel 0 carries on.
  s.start_discharge(1, 5.0);
  s.advance(0.1);
  EXPECT_NEAR(s->channel_readings(1).value.current_a, -5.0, kNoiseSigmas * 0.005);
  EXPECT_NEAR(s->channel_readings(0).value.current_a, -30.0, kNoiseSigmas * 0.005);
  EXPECT_EQ(s->channel_readings(0).value.stat, 2);
}

TEST(SimRig, ClientReconnectsAfterADroppedLinkAndTheTestCarriesOn) {
  auto sim = start_sim(write_rig("drop.toml", one_channel_rig(1.0, 0.0)), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  s.start_discharge(0, 10.0);
  s.fault({{"Kind", "drop"}, {"At_s", 0.5}});
  auto lost = s->call("hilstand.sim", {{"Advance_s", 1.0}});  // crosses 0.5 s: the link drops
  EXPECT_FALSE(lost.ok());
  auto rd = s->channel_readings(0);  // reconnects on demand
  ASSERT_TRUE(rd.ok()) << rd.message;
  EXPECT_GE(s->counters().reconnects, 1u);
  EXPECT_EQ(rd.value.stat, 2);
  EXPECT_NEAR(rd.value.test_time_s, 1.0, 1e-9);  // the advance happened before the drop
}

TEST(SimRig, ScriptedDropRefusesConnectionsForItsDuration) {
  const std::string fault =
      "[[fault]]\nkind = \"drop\"\nat = { value = 1, unit = \"s\" }\nduration = { value = 0.4, unit = \"s\" }\n";
  auto sim = start_sim(write_rig("drop-script.toml", one_channel_rig(1.0, 0.0, fault)), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  EXPECT_TRUE(s->system_info().ok());
  EXPECT_FALSE(s->call("hilstand.sim", {{"Advance_s", 1.0}}).ok());
  const auto t0 = std::chrono::steady_clock::now();
  auto info = s->system_info();  // reconnects with back-off until the cycler is back
  ASSERT_TRUE(info.ok()) << info.message;
  EXPECT_GE(s->counters().connect_failures, 1u);
  EXPECT_GT(std::chrono::steady_clock::now() - t0, 200ms);
}

TEST(SimRig, AStalledCyclerTimesOutThenAnswersAgain) {
  auto sim = start_sim(write_rig("stall.toml", one_channel_rig(1.0, 0.0)), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0), test_options(300ms));
  s.fault({{"Kind", "stall"}, {"Duration_s", 0.5}});
  expect_timeouts_through_a_stall(s, 500ms);
}

TEST(SimRig, GarbageBeforeAReplyIsDroppedByTheClient) {
  auto sim = start_sim(write_rig("garbage.toml", one_channel_rig(1.0, 0.0)), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  s.fault({{"Kind", "garbage"}});
  auto r = s->system_info();  // the fault's own reply already carried the garbage
  ASSERT_TRUE(r.ok()) << r.message;
  EXPECT_EQ(r.value.test_channels, 1);
  EXPECT_EQ(s->counters().bad_frames_dropped, 1u);
}

TEST(SimRig, NoStaleReplyIsTakenForTheNextOneOverAPseudoTerminal) {
  auto sim = start_sim(write_rig("stale.toml", one_channel_rig(1.0, 0.0)), {"--virtual-time", "--pty"});
  ASSERT_EQ(sim->addresses().cycler.size(), 2u);
  const std::string serial = sim->addresses().cycler.at(1);
  ASSERT_THAT(serial, HasSubstr("serial:///dev/"));
  Session s(serial, test_options(400ms));
  ASSERT_TRUE(s->system_info().ok());
  s.fault({{"Kind", "delay"}, {"Delay_s", 1.0}, {"Duration_s", 0.2}});
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_EQ(s->channel_readings(0).status, CallStatus::kTimeout);  // its reply comes 1 s late
  auto info = s->system_info();  // prompt again: the delay window is over
  ASSERT_TRUE(info.ok()) << info.message;
  // Keep asking until the late (4,7) reply has come in and been dropped:
  // every answer before and after it must be the system info asked for.
  while (s->counters().stale_replies_dropped == 0 && std::chrono::steady_clock::now() - t0 < 10s) {
    auto next = s->system_info();
    ASSERT_TRUE(next.ok()) << next.message;
    EXPECT_EQ(next.value.test_channels, 1);
  }
  EXPECT_EQ(s->counters().stale_replies_dropped, 1u);
  auto info2 = s->system_info();
  ASSERT_TRUE(info2.ok()) << info2.message;
  EXPECT_EQ(info2.value.test_channels, 1);
  EXPECT_EQ(s->counters().stale_replies_dropped, 1u);
}

TEST(SimRig, ServesTheCyclerOverAPseudoTerminal) {
  auto sim = start_sim(stand_rig(), {"--virtual-time", "--pty"});
  Session s(sim->addresses().cycler.at(1));
  auto info = s->system_info();
  ASSERT_TRUE(info.ok()) << info.message;
  EXPECT_EQ(info.value.test_channels, 2);
  EXPECT_EQ(info.value.aux_channels, 6);
  s.start_discharge(1, 12.0);
  s.advance(0.5);
  EXPECT_NEAR(s->channel_readings(1).value.current_a, -12.0, kNoiseSigmas * 0.005);
}

TEST(SimRig, RelayBoardOverTcpWhenAsked) {
  auto sim = start_sim(write_rig("relay-tcp.toml", one_channel_rig(0.9, 0.0)),
                       {"--virtual-time", "--relay-listen", "127.0.0.1:0"});
  ASSERT_THAT(sim->addresses().relay.at(0), HasSubstr("tcp://127.0.0.1:"));
  Session s(sim->addresses().cycler.at(0));
  RelayLink relays(sim->addresses().relay.at(0));
  relays.set(2, true);
  EXPECT_TRUE(s.wait_relay(2, true));
  EXPECT_DOUBLE_EQ(s.state()["Channels"][0]["ParasiticResistance_ohm"].get<double>(), 5.0);
}

TEST(SimRig, AdvanceIsRefusedInRealTime) {
  auto sim = start_sim(write_rig("rt.toml", one_channel_rig(1.0, 0.0)));
  Session s(sim->addresses().cycler.at(0));
  auto r = s->call("hilstand.sim", {{"Advance_s", 1.0}});
  EXPECT_EQ(r.status, CallStatus::kRpcError);
  EXPECT_THAT(r.message, HasSubstr("--virtual-time"));
}

TEST(SimRig, ExitsCleanlyOnSigterm) {
  auto sim = start_sim(stand_rig());
  EXPECT_EQ(sim->stop(), 0);
}

// SimProcess asks for the simulator to get SIGTERM when its parent dies
// (hilstand-sim --parent-pid). A simulator serving nobody writes nothing, so
// only that request can end it here.
TEST(SimRig, ExitsWhenTheProcessThatStartedItIsKilled) {
  int fds[2];
  ASSERT_EQ(::pipe(fds), 0);
  const pid_t starter = ::fork();
  ASSERT_GE(starter, 0);
  if (starter == 0) {
    ::close(fds[0]);
    pid_t sim_pid = -1;
    try {
      SimProcess sim(sim_binary(), {"--rig", stand_rig(), "--listen", "127.0.0.1:0"});
      sim_pid = sim.pid();
      (void)!::write(fds[1], &sim_pid, sizeof sim_pid);
      for (;;) ::pause();  // until killed
    } catch (...) {
      (void)!::write(fds[1], &sim_pid, sizeof sim_pid);
      ::_exit(1);
    }
  }
  ::close(fds[1]);
  pid_t sim_pid = -1;
  ASSERT_EQ(::read(fds[0], &sim_pid, sizeof sim_pid), static_cast<ssize_t>(sizeof sim_pid));
  ::close(fds[0]);
  ASSERT_GT(sim_pid, 0) << "the starter could not start hilstand-sim";
  ::kill(starter, SIGKILL);
  ::waitpid(starter, nullptr, 0);
  const bool gone = testing::wait_for_exit(sim_pid, 20s);
  EXPECT_TRUE(gone) << "hilstand-sim " << sim_pid << " outlived the process that started it";
  if (!gone) ::kill(sim_pid, SIGKILL);
}

TEST(SimRig, ABadRigFileIsReportedWithFileLineAndColumn) {
  const std::string path = write_rig("bad.toml", "[rig]\nseed = 1\nwatchdog = { value = 2, unit = \"furlong\" }\n");
  try {
    start_sim(path);
    FAIL() << "hilstand-sim started with a bad rig file";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(e.what(), HasSubstr("bad.toml:3:"));
    EXPECT_THAT(e.what(), HasSubstr("furlong"));
    EXPECT_THAT(e.what(), HasSubstr("[[channel]]"));  // every problem at once
  }
}

}  // namespace
}  // namespace hilstand::simtest
