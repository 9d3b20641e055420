// MacNetCycler (drivers/stand/macnet_stand.h), the runner's cycler role on
// MacNet, against the fake cycler over loopback TCP: what the simulator cannot
// be made to do (NaN, a reply for another channel, an echo that differs), and
// preparation from every channel state the cycler may report.

#include "stand/macnet_stand.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <regex>

#include "fake_cycler.h"

namespace hilstand {
namespace {

using namespace std::chrono_literals;
using ::testing::HasSubstr;
using hilstand::testing::default_result;
using hilstand::testing::FakeCycler;
using hilstand::testing::TcpListener;
using macnet::encode_result;
using macnet::Json;
using macnet::Request;

macnet::ClientOptions fast_options() {
  macnet::ClientOptions o;
  o.reply_timeout = 300ms;
  o.reconnect.max_attempts = 2;
  o.sleep = [](transport::Timeout) {};
  return o;
}

int fnum_of(const Request& r) { return r.params.value("FClass", 0) * 100 + r.params.value("FNum", 0); }

// What the DeviceError thrown by `f` says; empty when nothing was thrown.
template <class F>
std::string device_error(F&& f) {
  try {
    f();
  } catch (const DeviceError& e) {
    return e.what();
  }
  return {};
}

CyclerLimits some_limits() {
  CyclerLimits l;
  l.v_min_v = 33;
  l.v_max_v = 42.5;
  l.i_max_discharge_a = 105;
  l.i_max_charge_a = 0.1;
  return l;
}

struct Fixture {
  explicit Fixture(hilstand::testing::CyclerScript script) : cycler(std::move(script)) { cycler.serve_tcp(listener); }
  TcpListener listener;
  FakeCycler cycler;
  macnet::MacNetClient client{transport::make_stream(listener.uri()), [] { return std::chrono::steady_clock::now(); },
                              fast_options()};
  MacNetCycler stand{client, 0, 2, /*real_time=*/true};
};

// Channel readings of an available channel, unless `stat` says otherwise.
Json readings(const Request& r, int stat, int rf2 = 0) {
  Json res = default_result(r);
  res["Stat"] = stat;
  res["RF2"] = rf2;
  return res;
}

TEST(MacNetStand, AnEchoOfTheSafetyLimitsThatDiffersInAnyFieldEndsThePreparationNamingIt) {
  for (const std::string field : {"VSafeMax", "VSafeMin", "ISafeChg", "ISafeDis", "PBatSafeChg", "PBatSafeDis"}) {
    SCOPED_TRACE(field);
    Fixture f([&](const Request& r, int) {
      if (fnum_of(r) == 407) return encode_result(r.id, readings(r, 0));
      Json res = default_result(r);
      if (fnum_of(r) == 610) res[field] = res[field].get<double>() * 0.5;  // took half of what was asked
      return encode_result(r.id, res);
    });
    const std::string error = device_error([&] { f.stand.program_limits(some_limits()); });
    EXPECT_THAT(error, HasSubstr("safety limits (6,10) not taken as sent: " + field + " asked"));
  }
}

TEST(MacNetStand, AnExactEchoIsTaken) {
  Fixture f([](const Request& r, int) {
    return encode_result(r.id, fnum_of(r) == 407 ? readings(r, 0) : default_result(r));
  });
  EXPECT_EQ(device_error([&] { f.stand.program_limits(some_limits()); }), "");
}

TEST(MacNetStand, NaNInAReadingEndsTheRunNamingTheReadingNotATimeout) {
  Fixture f([](const Request& r, int) {
    std::string out = encode_result(r.id, default_result(r));
    if (fnum_of(r) == 407) out = std::regex_replace(out, std::regex("\"Current\":[^,}]+"), "\"Current\":NaN");
    return out;
  });
  const std::string error = device_error([&] { (void)f.stand.read(); });
  EXPECT_THAT(error, HasSubstr("channel readings (4,7): bad reply"));
  EXPECT_THAT(error, HasSubstr("\"Current\" is not a finite number: the cycler sent NaN"));
  EXPECT_THAT(error, ::testing::Not(HasSubstr("timeout")));
}

TEST(MacNetStand, AnOverflowingAuxValueEndsTheRunNamingIt) {
  Fixture f([](const Request& r, int) {
    std::string out = encode_result(r.id, default_result(r));
    if (fnum_of(r) == 404) out.replace(out.find("11.05"), 5, "1e999");
    return out;
  });
  const std::string error = device_error([&] { (void)f.stand.read(); });
  EXPECT_THAT(error, HasSubstr("auxiliary readings (4,4): bad reply"));
  EXPECT_THAT(error, HasSubstr("\"AuxValues\"[1] is not a finite number: the cycler sent 1e999"));
}

TEST(MacNetStand, AReadingForAnotherChannelEndsTheRunNamingIt) {
  Fixture f([](const Request& r, int) {
    Json res = default_result(r);
    if (fnum_of(r) == 407) res["Chan"] = 5;
    return encode_result(r.id, res);
  });
  EXPECT_THAT(device_error([&] { (void)f.stand.read(); }), HasSubstr("the reply is for Chan 5"));
}

TEST(MacNetStand, ARejectedSetPointKeepsTheCyclersResultCode) {
  Fixture f([](const Request& r, int) {
    Json res = default_result(r);
    if (fnum_of(r) == 608) res["Result"] = 4;  // direct mode not active
    return encode_result(r.id, res);
  });
  const std::string error = device_error([&] { (void)f.stand.set_current(12.0); });
  EXPECT_THAT(error, HasSubstr("set point 12.000 A (6,8)"));
  EXPECT_THAT(error, HasSubstr("Result 4"));
}

// Preparation: every state the cycler can report ends idle, relays having
// been opened by the runner before; the finding is noted for the run record.
struct Finding {
  int stat, rf2;
  std::vector<int> commands;  // (6,x) sent, in order
  std::string note;
};

TEST(MacNetStand, PreparationBringsTheChannelFromAnyStateToIdleAndNotesWhatItFound) {
  const Finding cases[] = {
      {0, 0, {610}, ""},
      {2, 0, {603, 605, 610}, "found channel 1 active (Stat 2, RF1 2, RF2 0, TestTime 12.5 s): suspended (6,3), reset"},
      {3, 194, {605, 610}, "found channel 1 suspended (Stat 3, RF1 2, RF2 194, TestTime 12.5 s): reset (6,5)"},
      {4, 131, {605, 610}, "found channel 1 completed (Stat 4, RF1 2, RF2 131"},
      {5, 0, {605, 610}, "found channel 1 in a problem state (Stat 5"},
  };
  for (const auto& c : cases) {
    SCOPED_TRACE(c.stat);
    std::atomic<bool> reset{false};
    Fixture f([&](const Request& r, int) {
      if (fnum_of(r) == 605) reset = true;
      if (fnum_of(r) == 407) return encode_result(r.id, reset ? readings(r, 0) : readings(r, c.stat, c.rf2));
      return encode_result(r.id, default_result(r));
    });
    std::vector<std::string> notes;
    f.stand.on_note([&](const std::string& n) { notes.push_back(n); });
    EXPECT_EQ(device_error([&] { f.stand.program_limits(some_limits()); }), "");
    std::vector<int> commands;
    for (const auto& r : f.cycler.requests()) {
      if (r.params.value("FClass", 0) == 6) commands.push_back(fnum_of(r));
    }
    EXPECT_EQ(commands, c.commands);
    if (c.note.empty()) {
      EXPECT_TRUE(notes.empty());
    } else {
      ASSERT_EQ(notes.size(), 1u);
      EXPECT_THAT(notes[0], HasSubstr(c.note));
    }
  }
}

TEST(MacNetStand, AChannelThatStaysBusyAfterTheResetEndsThePreparation) {
  Fixture f([](const Request& r, int) {
    return encode_result(r.id, fnum_of(r) == 407 ? readings(r, 3, 194) : default_result(r));
  });
  const std::string error = device_error([&] { f.stand.program_limits(some_limits()); });
  EXPECT_THAT(error, HasSubstr("found suspended (Stat 3, RF2 194), reset (6,5), and it is still Stat 3"));
  for (const auto& r : f.cycler.requests()) EXPECT_NE(fnum_of(r), 610) << "limits programmed on a busy channel";
}

TEST(MacNetStand, AResetTheCyclerRefusesKeepsItsResultCode) {
  Fixture f([](const Request& r, int) {
    Json res = fnum_of(r) == 407 ? readings(r, 3, 194) : default_result(r);
    if (fnum_of(r) == 605) res["Result"] = 1;
    return encode_result(r.id, res);
  });
  const std::string error = device_error([&] { f.stand.program_limits(some_limits()); });
  EXPECT_THAT(error, HasSubstr("the channel was found suspended (Stat 3, RF2 194); reset (6,5)"));
  EXPECT_THAT(error, HasSubstr("Result 1"));
}

}  // namespace
}  // namespace hilstand

namespace hilstand {
namespace {

// Runs in parallel: the channels of one connection carried together by
// MacNetTickLink, each answer to its own channel, one channel's refusal its own.
TEST(MacNetTickLink, EveryChannelsSetPointAndReadingGoTogetherAndAnErrorStaysWithItsChannel) {
  Fixture f([](const Request& r, int) {
    Json res = default_result(r);
    const int chan = r.params.value("Chan", 0);
    if (fnum_of(r) == 407) res["Current"] = -10.0 * (chan + 1);  // each channel its own current
    if (fnum_of(r) == 404) res["AuxValues"] = {11.0 + chan, 11.0 + chan, 10.0 * (chan + 1)};
    if (fnum_of(r) == 608 && chan == 2) res["Result"] = 4;  // direct mode not active on channel 3
    return encode_result(r.id, res);
  });
  MacNetTickLink link(f.client);
  std::vector<std::unique_ptr<MacNetCycler>> cyclers;
  for (int ch = 0; ch < 4; ++ch) {
    cyclers.push_back(std::make_unique<MacNetCycler>(f.client, ch, 2, /*real_time=*/false));
    cyclers.back()->set_tick_link(&link);
    EXPECT_EQ(cyclers.back()->tick_link(), &link);
  }
  std::vector<TickCall> sets(4), reads(4);
  std::vector<TickCall*> calls;
  for (int ch = 0; ch < 4; ++ch) {
    sets[ch].kind = TickCall::Kind::kSetCurrent;
    sets[ch].cycler = cyclers[ch].get();
    sets[ch].current_a = 5.0 + ch;
    reads[ch].kind = TickCall::Kind::kRead;
    reads[ch].cycler = cyclers[ch].get();
    calls.push_back(&sets[ch]);
    calls.push_back(&reads[ch]);
  }
  const auto sent_before = f.client.counters().requests_sent;
  link.carry(calls);
  // Four set points, then four (4,7) and four (4,4).
  EXPECT_EQ(f.client.counters().requests_sent - sent_before, 12u);
  for (int ch = 0; ch < 4; ++ch) {
    SCOPED_TRACE(ch);
    if (ch == 2) {
      ASSERT_TRUE(sets[ch].error);
      try {
        std::rethrow_exception(sets[ch].error);
      } catch (const DeviceError& e) {
        EXPECT_THAT(e.what(), HasSubstr("Result 4"));
      }
    } else {
      EXPECT_FALSE(sets[ch].error);
      EXPECT_EQ(sets[ch].set_result, SetPointResult::kOk);
    }
    ASSERT_FALSE(reads[ch].error);
    EXPECT_DOUBLE_EQ(reads[ch].reading.cycler_current_a, 10.0 * (ch + 1));
    EXPECT_DOUBLE_EQ(reads[ch].reading.battery_current_a, 10.0 * (ch + 1));
    EXPECT_EQ(reads[ch].reading.pack_voltage_v, (std::vector<double>{11.0 + ch, 11.0 + ch}));
  }
  // The set points in request order, each with its own channel and current.
  std::vector<std::pair<int, double>> set_points;
  for (const auto& r : f.cycler.requests()) {
    if (fnum_of(r) == 608) set_points.emplace_back(r.params.value("Chan", -1), r.params.value("Current", 0.0));
  }
  EXPECT_EQ(set_points, (std::vector<std::pair<int, double>>{{0, 5.0}, {1, 6.0}, {2, 7.0}, {3, 8.0}}));
}

}  // namespace
}  // namespace hilstand
