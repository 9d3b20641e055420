#include "relay/relay_bank.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "../transport/loopback.h"
#include "common/error.h"
#include "support/input_error.h"

#include <thread>

namespace hilstand::relay {
namespace {

using namespace std::chrono_literals;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using hilstand::testing::FdPeer;
using hilstand::testing::PtyPair;
using hilstand::testing::TcpListener;

RelayBankConfig bank() {
  return {{{1, 10.0}, {2, 10.0}, {3, 47.0}}, 0.02};
}

RelayBankOptions fast() {
  RelayBankOptions o;
  o.write_timeout = 300ms;
  o.reconnect.max_attempts = 3;
  o.sleep = [](transport::Timeout) {};
  return o;
}

// Reads relay commands from the device side until n have arrived (or 1 s).
std::vector<RelayCommand> receive(FdPeer& peer, RelayDecoder& decoder, std::size_t n) {
  std::vector<RelayCommand> out;
  const auto until = std::chrono::steady_clock::now() + 1s;
  while (out.size() < n && std::chrono::steady_clock::now() < until) {
    std::string bytes;
    if (!peer.read_some(bytes, 50ms)) break;
    decoder.feed(bytes);
    while (auto c = decoder.next()) out.push_back(*c);
  }
  return out;
}

TEST(ChooseChannels, PicksASingleResistorOrAParallelCombination) {
  const auto cfg = bank();
  auto one = choose_channels(cfg, 47.0);
  ASSERT_TRUE(one);
  EXPECT_THAT(one->channels, ElementsAre(3));
  auto parallel = choose_channels(cfg, 5.0);  // 10 || 10
  ASSERT_TRUE(parallel);
  EXPECT_THAT(parallel->channels, ElementsAre(1, 2));
  EXPECT_DOUBLE_EQ(parallel->resistance_ohm, 5.0);
  auto three = choose_channels(cfg, 4.5);  // 10 || 10 || 47 = 4.5 ohm
  ASSERT_TRUE(three);
  EXPECT_THAT(three->channels, ElementsAre(1, 2, 3));
  EXPECT_NEAR(three->resistance_ohm, 1.0 / (0.1 + 0.1 + 1.0 / 47), 1e-12);
}

TEST(ChooseChannels, PrefersFewerChannelsAndHonoursTolerance) {
  const auto cfg = bank();
  auto ten = choose_channels(cfg, 10.0);  // ch1 or ch2, one relay either way
  ASSERT_TRUE(ten);
  EXPECT_EQ(ten->channels.size(), 1u);
  EXPECT_TRUE(choose_channels(cfg, 10.15));   // within 2 %
  EXPECT_FALSE(choose_channels(cfg, 20.0));   // nothing near 20 ohm
  EXPECT_FALSE(choose_channels(cfg, -1.0));
  auto open = choose_channels(cfg, kOpenCircuitOhm);
  ASSERT_TRUE(open);
  EXPECT_TRUE(open->channels.empty());
}

TEST(RelayBankConfig, RejectsBadConfigurationsNamingTheSource) {
  auto error_of = [](const RelayBankConfig& c) { return hilstand::testing::input_error_of([&] { validate(c, "rig.toml"); }); };
  EXPECT_THAT(error_of({{{0, 10}}, 0.02}), HasSubstr("rig.toml: relay channel 0 is outside 1..255"));
  EXPECT_THAT(error_of({{{1, 10}, {1, 20}}, 0.02}), HasSubstr("appears twice"));
  EXPECT_THAT(error_of({{{1, 0}}, 0.02}), HasSubstr("must be positive"));
}

TEST(RelayBank, OpensEveryRelayOnConnectSwitchesBreakBeforeMakeAndOpensOnDestruction) {
  PtyPair pty;
  RelayDecoder device;
  {
    RelayBank relays(transport::make_stream(pty.uri("baud=9600")), bank(), fast());
    ASSERT_TRUE(relays.connect().ok());
    EXPECT_THAT(receive(pty.master(), device, 3),
                ElementsAre(RelayCommand{1, false}, RelayCommand{2, false}, RelayCommand{3, false}));

    auto five = relays.set_resistance(5.0);
    ASSERT_TRUE(five.ok()) << five.message;
    EXPECT_THAT(receive(pty.master(), device, 2), ElementsAre(RelayCommand{1, true}, RelayCommand{2, true}));

    // 5 ohm -> 47 ohm: both 10 ohm relays open before the 47 ohm one closes.
    ASSERT_TRUE(relays.set_resistance(47.0).ok());
    EXPECT_THAT(receive(pty.master(), device, 3),
                ElementsAre(RelayCommand{1, false}, RelayCommand{2, false}, RelayCommand{3, true}));
    EXPECT_DOUBLE_EQ(relays.resistance_ohm(), 47.0);

    auto none = relays.set_resistance(20.0);
    EXPECT_EQ(none.status, LoadStatus::kNoCombination);
    EXPECT_THAT(none.message, HasSubstr("20 ohm"));
    EXPECT_DOUBLE_EQ(relays.resistance_ohm(), 47.0);  // unchanged
  }
  // The destructor opened everything.
  EXPECT_THAT(receive(pty.master(), device, 3),
              ElementsAre(RelayCommand{1, false}, RelayCommand{2, false}, RelayCommand{3, false}));
  EXPECT_EQ(device.discarded_bytes(), 0u);
}

// One relay at a time, as the guardian passes on its controller's commands:
// each sent as asked, the resistance across the string followed; a relay not
// in the bank refused and nothing sent.
TEST(RelayBank, SetsOneRelayAtATimeAndRefusesOneNotInTheBank) {
  PtyPair pty;
  RelayDecoder device;
  RelayBank relays(transport::make_stream(pty.uri()), bank(), fast());
  ASSERT_TRUE(relays.connect().ok());
  ASSERT_EQ(receive(pty.master(), device, 3).size(), 3u);
  ASSERT_TRUE(relays.set_relay(2, true).ok());
  EXPECT_DOUBLE_EQ(relays.resistance_ohm(), 10.0);
  ASSERT_TRUE(relays.set_relay(3, true).ok());
  EXPECT_NEAR(relays.resistance_ohm(), 1.0 / (1.0 / 10 + 1.0 / 47), 1e-12);
  EXPECT_THAT(relays.closed_channels(), ElementsAre(2, 3));
  ASSERT_TRUE(relays.set_relay(2, false).ok());
  EXPECT_DOUBLE_EQ(relays.resistance_ohm(), 47.0);
  EXPECT_THAT(receive(pty.master(), device, 3),
              ElementsAre(RelayCommand{2, true}, RelayCommand{3, true}, RelayCommand{2, false}));
  const auto refused = relays.set_relay(6, true);
  EXPECT_EQ(refused.status, LoadStatus::kNoCombination);
  EXPECT_THAT(refused.message, HasSubstr("relay 6 is not in the bank"));
  EXPECT_TRUE(receive(pty.master(), device, 1).empty());
  EXPECT_DOUBLE_EQ(relays.resistance_ohm(), 47.0);
}

TEST(RelayBank, ConnectsOnDemandAndReportsOpenAsAnOpenCircuit) {
  PtyPair pty;
  RelayDecoder device;
  RelayBank relays(transport::make_stream(pty.uri()), bank(), fast());
  ASSERT_TRUE(relays.set_resistance(10.0).ok());  // connects on demand, opening all first
  auto got = receive(pty.master(), device, 4);
  ASSERT_EQ(got.size(), 4u);
  EXPECT_FALSE(got[0].closed);
  EXPECT_TRUE(got[3].closed);
  ASSERT_TRUE(relays.open_all().ok());
  EXPECT_EQ(relays.resistance_ohm(), kOpenCircuitOhm);
}

TEST(RelayBank, OverTcpAfterTheLinkDropsReconnectsAndOpensEveryRelay) {
  TcpListener listener;
  RelayDecoder first_device;
  RelayBank relays(transport::make_stream(listener.uri()), bank(), fast());
  ASSERT_TRUE(relays.connect().ok());
  FdPeer first = listener.accept(1s);
  ASSERT_TRUE(first.valid());
  ASSERT_TRUE(relays.set_resistance(5.0).ok());
  EXPECT_EQ(receive(first, first_device, 5).size(), 5u);
  first.reset();  // the board (or its TCP gateway) drops the link

  // A write into a dropped TCP link can still succeed once (the kernel
  // buffers it before the reset arrives); the next one fails.
  LoadResult r;
  for (int i = 0; i < 10 && r.ok(); ++i) {
    r = relays.set_resistance(i % 2 == 0 ? 47.0 : 10.0);
    std::this_thread::sleep_for(10ms);
  }
  ASSERT_EQ(r.status, LoadStatus::kLinkDown);
  EXPECT_THAT(r.message, HasSubstr("relays reopened after reconnect"));
  EXPECT_EQ(relays.counters().link_losses, 1u);
  EXPECT_EQ(relays.counters().reconnects, 1u);
  EXPECT_EQ(relays.resistance_ohm(), kOpenCircuitOhm);

  FdPeer second = listener.accept(1s);
  ASSERT_TRUE(second.valid());
  RelayDecoder second_device;
  EXPECT_THAT(receive(second, second_device, 3),
              ElementsAre(RelayCommand{1, false}, RelayCommand{2, false}, RelayCommand{3, false}));
}

TEST(RelayBank, UnreachableBoardIsLinkDown) {
  RelayBank relays(transport::make_stream("serial:///dev/hilstand-no-relay-board"), bank(), fast());
  auto r = relays.set_resistance(10.0);
  EXPECT_EQ(r.status, LoadStatus::kLinkDown);
  EXPECT_THAT(r.message, HasSubstr("/dev/hilstand-no-relay-board"));
}

}  // namespace
}  // namespace hilstand::relay
