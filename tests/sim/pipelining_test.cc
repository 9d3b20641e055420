// The MacNet client's pipelined calls (the *_many calls and (4,1)) against
// hilstand-sim as a process: a batch goes out in one write, every reply is
// matched by id whatever its order, one bad request fails alone, and with
// several requests in flight a foreign id matches nothing.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "sim_fixture.h"

namespace hilstand::simtest {
namespace {

using ::testing::HasSubstr;

TEST(Pipelining, ABatchOfReadingsIsAnsweredRequestForRequestInRequestOrder) {
  auto sim = start_sim(stand_rig(), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  s.start_discharge(0, 10.0);
  s.advance(0.5);
  const std::vector<int> chans = {1, 0, 1, 0, 0, 1};
  const auto rd = s->channel_readings_many(chans);
  const auto aux = s->aux_readings_many(chans);
  ASSERT_EQ(rd.size(), chans.size());
  ASSERT_EQ(aux.size(), chans.size());
  for (std::size_t k = 0; k < chans.size(); ++k) {
    ASSERT_TRUE(rd[k].ok()) << rd[k].message;
    ASSERT_TRUE(aux[k].ok()) << aux[k].message;
    EXPECT_EQ(rd[k].value.chan, chans[k]);
    // Channel 0 sinks 10 A, channel 1 nothing: each reply is its own channel's.
    EXPECT_NEAR(-rd[k].value.current_a, chans[k] == 0 ? 10.0 : 0.0, 0.1) << k;
    EXPECT_EQ(aux[k].value.values.size(), 3u);
  }
  EXPECT_EQ(s->counters().requests_sent, s->counters().replies_matched);
  EXPECT_EQ(s->counters().stale_replies_dropped, 0u);
}

TEST(Pipelining, SetPointsForManyChannelsGoInOneBatchAndTheThrottleIsPerChannel) {
  auto sim = start_sim(stand_rig(), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  s.start_discharge(0, 10.0);
  s.start_discharge(1, 5.0);
  s.advance(0.1);
  macnet::SetPoint a, b;
  a.current_a = 12.0;
  b.current_a = 7.0;
  a.mode = b.mode = macnet::ChannelMode::kDischarge;
  const auto r = s->set_direct_output_many({{0, a}, {1, b}, {0, a}});
  ASSERT_EQ(r.size(), 3u);
  EXPECT_TRUE(r[0].ok()) << r[0].message;
  EXPECT_TRUE(r[1].ok()) << r[1].message;
  // The same channel twice in one tick: the second is held back here, not sent.
  EXPECT_EQ(r[2].status, macnet::CallStatus::kThrottled);
  s.advance(0.1);
  const auto rd = s->channel_readings_many({0, 1});
  EXPECT_NEAR(-rd[0].value.current_a, 12.0, 0.1);
  EXPECT_NEAR(-rd[1].value.current_a, 7.0, 0.1);
}

TEST(Pipelining, ABadRequestInABatchFailsAloneAndTheOthersAreAnswered) {
  auto sim = start_sim(stand_rig(), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  const auto rd = s->channel_readings_many({0, 7, 1});
  ASSERT_EQ(rd.size(), 3u);
  EXPECT_TRUE(rd[0].ok()) << rd[0].message;
  EXPECT_EQ(rd[1].status, macnet::CallStatus::kRpcError);
  EXPECT_THAT(rd[1].message, HasSubstr("Invalid Chan 7"));
  EXPECT_TRUE(rd[2].ok()) << rd[2].message;
}

TEST(Pipelining, TheStatusOfEveryChannelComesInOneRequest) {
  auto sim = start_sim(stand_rig(), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  s.start_discharge(1, 5.0);
  const auto before = s->counters().requests_sent;
  const auto st = s->statuses(0, 2);
  ASSERT_TRUE(st.ok()) << st.message;
  EXPECT_EQ(s->counters().requests_sent, before + 1);
  ASSERT_EQ(st.value.size(), 2u);
  EXPECT_EQ(st.value[0].chan, 0);
  EXPECT_EQ(st.value[0].stat, 0);
  EXPECT_EQ(st.value[1].chan, 1);
  EXPECT_EQ(st.value[1].stat, 2);
}

TEST(Pipelining, WithSeveralRequestsInFlightAForeignIdMatchesNothingAndSuchALinkIsThenNotPipelined) {
  auto sim = start_sim(stand_rig(), {"--virtual-time"});
  macnet::ClientOptions o = test_options(300ms);
  o.reconnect.max_attempts = 2;
  Session s(sim->addresses().cycler.at(0), o);
  s.fault({{"Kind", "foreign_id"}});
  // Two in flight: nothing but the id could say which is which, so neither is taken.
  const auto both = s->channel_readings_many({0, 1});
  EXPECT_EQ(both[0].status, macnet::CallStatus::kTimeout);
  EXPECT_EQ(both[1].status, macnet::CallStatus::kTimeout);
  EXPECT_EQ(s->counters().foreign_id_replies_accepted, 0u);
  EXPECT_GE(s->counters().stale_replies_dropped, 2u);
  // One in flight: taken, as the interoperability rule says.
  ASSERT_TRUE(s->channel_readings(0).ok());
  EXPECT_EQ(s->counters().foreign_id_replies_accepted, 1u);
  // From then on a batch goes one request at a time, and each is answered.
  const auto again = s->channel_readings_many({0, 1});
  ASSERT_TRUE(again[0].ok()) << again[0].message;
  ASSERT_TRUE(again[1].ok()) << again[1].message;
  EXPECT_EQ(again[1].value.chan, 1);
  EXPECT_EQ(s->counters().foreign_id_replies_accepted, 3u);
}

}  // namespace
}  // namespace hilstand::simtest

namespace hilstand::simtest {
namespace {

TEST(Pipelining, ReadingsAndAuxOfManyChannelsComeInOneBatchEachPairItsChannels) {
  auto sim = start_sim(stand_rig(), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  s.start_discharge(0, 10.0);
  s.advance(0.5);
  const auto r = s->readings_and_aux_many({1, 0});
  ASSERT_EQ(r.size(), 2u);
  for (const auto& [ch, aux] : r) {
    ASSERT_TRUE(ch.ok()) << ch.message;
    ASSERT_TRUE(aux.ok()) << aux.message;
  }
  EXPECT_EQ(r[0].first.value.chan, 1);
  EXPECT_EQ(r[1].first.value.chan, 0);
  EXPECT_NEAR(-r[1].first.value.current_a, 10.0, 0.1);
  EXPECT_NEAR(r[1].second.value.values.at(2), 10.0, 0.1);  // the battery current sensor of channel 0
  EXPECT_NEAR(r[0].second.value.values.at(2), 0.0, 0.1);
}

// "hilstand.sim" Renew: a channel made what a fresh simulator has there, for
// runs in parallel on one simulator; never under a test that is running.
TEST(SimRenew, AChannelIsRenewedToItsFreshStateOnlyWhenNoTestIsActive) {
  auto sim = start_sim(stand_rig(), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  const auto fresh = s->aux_readings(0);
  ASSERT_TRUE(fresh.ok()) << fresh.message;
  s.start_discharge(0, 60.0);
  s.advance(0.5);
  auto renew = [&](const Json& p) { return s->call("hilstand.sim", Json{{"Renew", p}}); };
  const auto busy = renew({{"Chan", 0}, {"Seed", 3}});
  EXPECT_FALSE(busy.ok());
  EXPECT_THAT(busy.message, HasSubstr("a test is active on the channel"));
  for (int k = 0; k < 90; ++k) {  // 90 s at 60 A, inside the watchdog
    ASSERT_TRUE(s.set_current(0, 60.0).ok());
    s.advance(1.0);
  }
  ASSERT_TRUE(s->suspend(0).ok());
  ASSERT_TRUE(s->reset(0).ok());
  s.advance(5);
  const auto drained = s->aux_readings(0);
  ASSERT_TRUE(drained.ok());
  EXPECT_LT(drained.value.values[0], fresh.value.values[0] - 0.1);  // 1.5 Ah of the pack's 6.6
  const auto ok = renew({{"Chan", 0}, {"Seed", 3}});
  ASSERT_TRUE(ok.ok()) << ok.message;
  const auto renewed = s->aux_readings(0);
  ASSERT_TRUE(renewed.ok());
  EXPECT_NEAR(renewed.value.values[0], fresh.value.values[0], 0.02);  // full again, within the sensor noise
  for (const Json& bad : {Json{{"Chan", 9}, {"Seed", 1}}, Json{{"Chan", 0}, {"Seed", -1}}, Json{{"Chan", 0.5}, {"Seed", 1}},
                          Json{{"Seed", 1}}, Json(3)}) {
    const auto r = renew(bad);
    EXPECT_FALSE(r.ok()) << bad.dump();
    EXPECT_THAT(r.message, HasSubstr("Renew")) << bad.dump();
  }
}

}  // namespace
}  // namespace hilstand::simtest
