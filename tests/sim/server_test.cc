// SimServer inside the test process, on its own thread: the real MacNet client
// over loopback TCP and the real relay bank over the server's pseudo-terminal,
// then a stop that closes the port.

#include "sim/server.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <exception>
#include <string>
#include <thread>

#include "relay/relay_bank.h"
#include "sim/rig_file.h"
#include "sim_fixture.h"

namespace hilstand::simtest {
namespace {

using ::testing::HasSubstr;
using ::testing::StartsWith;
using macnet::CallStatus;

sim::ServerOptions loopback_virtual_time() {
  sim::ServerOptions o;
  o.cycler = {"127.0.0.1", 0};
  o.virtual_time = true;
  return o;
}

// The server and the thread that runs it; stop() joins.
class ServerThread {
 public:
  ServerThread(const sim::RigConfig& rig, sim::ServerOptions options)
      : server_(rig, std::move(options)), thread_([this] {
          try {
            server_.run();
          } catch (const std::exception& e) {
            error_ = e.what();
          }
        }) {}
  ~ServerThread() { stop(); }

  const sim::ServerAddresses& addresses() const { return server_.addresses(); }
  void stop() {
    server_.stop();
    if (thread_.joinable()) thread_.join();
  }
  const std::string& error() const { return error_; }  // read after stop()

 private:
  sim::SimServer server_;
  std::string error_;
  std::thread thread_;
};

sim::RigConfig test_rig(const std::string& name) {
  const std::string text = one_channel_rig(0.9, 0.0);
  return sim::parse_rig_file(write_rig(name, text), text);
}

relay::RelayBankConfig the_rigs_bank() {
  relay::RelayBankConfig c;
  c.channels = {{1, 10.0}, {2, 5.0}, {3, 1.0}};
  return c;
}

TEST(SimServer, ReportsALoopbackPortAndARelayPseudoTerminal) {
  ServerThread sim(test_rig("server-addresses.toml"), loopback_virtual_time());
  ASSERT_EQ(sim.addresses().cycler.size(), 1u);
  EXPECT_THAT(sim.addresses().cycler[0], StartsWith("tcp://127.0.0.1:"));
  EXPECT_NE(sim.addresses().cycler[0], "tcp://127.0.0.1:0");  // the port it got, not the one asked for
  ASSERT_EQ(sim.addresses().relay.size(), 1u);
  EXPECT_THAT(sim.addresses().relay[0], StartsWith("serial:///dev/"));
}

TEST(SimServer, AnswersSystemInfoADirectModeStartAndASetPointInProcess) {
  ServerThread sim(test_rig("server-direct.toml"), loopback_virtual_time());
  Session s(sim.addresses().cycler.at(0));
  auto info = s->system_info();
  ASSERT_TRUE(info.ok()) << info.message;
  EXPECT_EQ(info.value.system_id, "hilstand-sim");
  EXPECT_EQ(info.value.test_channels, 1);
  EXPECT_EQ(info.value.aux_channels, 3);  // two packs and the battery current
  s.start_discharge(0, 10.0);
  s.advance(0.1);
  const auto set = s.set_current(0, 20.0);
  ASSERT_TRUE(set.ok()) << set.message;
  s.advance(0.1);
  const auto rd = s->channel_readings(0);
  ASSERT_TRUE(rd.ok()) << rd.message;
  EXPECT_EQ(rd.value.stat, 2);
  EXPECT_DOUBLE_EQ(rd.value.current_a, -20.0);  // no noise in this rig; discharge negative
  EXPECT_NEAR(rd.value.test_time_s, 0.2, 1e-9);
  EXPECT_DOUBLE_EQ(s.state()["Channels"][0]["LoadCurrent_A"].get<double>(), 20.0);
  sim.stop();
  EXPECT_EQ(sim.error(), "");
}

TEST(SimServer, TheRelayBankSwitchesTheRigsResistorsOverItsLink) {
  ServerThread sim(test_rig("server-relay.toml"), loopback_virtual_time());
  Session s(sim.addresses().cycler.at(0));
  relay::RelayBank bank(transport::make_stream(sim.addresses().relay.at(0)), the_rigs_bank());
  const auto connected = bank.connect();  // opens every relay first
  ASSERT_TRUE(connected.ok()) << connected.message;
  const auto set = bank.set_resistance(5.0);
  ASSERT_TRUE(set.ok()) << set.message;
  EXPECT_EQ(bank.closed_channels(), std::vector<int>{2});
  ASSERT_TRUE(s.wait_relay(2, true));
  EXPECT_DOUBLE_EQ(s.state()["Channels"][0]["ParasiticResistance_ohm"].get<double>(), 5.0);
  ASSERT_TRUE(bank.open_all().ok());
  ASSERT_TRUE(s.wait_relay(2, false));
  EXPECT_TRUE(s.state()["Channels"][0]["ParasiticResistance_ohm"].is_null());
}

TEST(SimServer, AStalledCyclerTimesOutThenAnswersAgain) {
  ServerThread sim(test_rig("server-stall.toml"), loopback_virtual_time());
  Session s(sim.addresses().cycler.at(0), test_options(300ms));
  s.fault({{"Kind", "stall"}, {"Duration_s", 0.5}});
  expect_timeouts_through_a_stall(s, 500ms);
}

TEST(SimServer, StopJoinsTheThreadAndClosesThePort) {
  ServerThread sim(test_rig("server-stop.toml"), loopback_virtual_time());
  const std::string uri = sim.addresses().cycler.at(0);
  Session s(uri);
  ASSERT_TRUE(s->system_info().ok());
  sim.stop();  // returns once the server's thread has joined
  EXPECT_EQ(sim.error(), "");
  auto fresh = transport::make_stream(uri);
  const auto connect = fresh->connect(500ms);
  EXPECT_EQ(connect.status, transport::IoStatus::kError) << connect.message;  // refused
  macnet::ClientOptions no_retry = test_options(300ms);
  no_retry.reconnect.max_attempts = 1;
  Session late(uri, no_retry);
  EXPECT_EQ(late->system_info().status, CallStatus::kLinkDown);
  // The link that was open is closed too.
  EXPECT_FALSE(s->system_info().ok());
}

TEST(SimServer, AStopBeforeRunMakesRunReturnAtOnce) {
  sim::SimServer server(test_rig("server-early-stop.toml"), loopback_virtual_time());
  server.stop();
  server.run();  // would block for good if the stop were lost
  auto fresh = transport::make_stream(server.addresses().cycler.at(0));
  EXPECT_FALSE(fresh->connect(500ms).ok());
}

TEST(SimServer, ABindFailureThrows) {
  ServerThread first(test_rig("server-bind-a.toml"), loopback_virtual_time());
  const std::string uri = first.addresses().cycler.at(0);
  sim::ServerOptions same = loopback_virtual_time();
  same.cycler.port = static_cast<std::uint16_t>(std::stoi(uri.substr(uri.rfind(':') + 1)));
  try {
    sim::SimServer second(test_rig("server-bind-b.toml"), same);
    FAIL() << "a second server bound " << uri;
  } catch (const std::exception& e) {
    EXPECT_THAT(std::string(e.what()), HasSubstr("in use"));
  }
}

}  // namespace
}  // namespace hilstand::simtest
