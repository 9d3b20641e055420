// The client against MacNet servers that answer as some in the field do:
// pretty-printed replies over several lines, keys in any order with extra
// keys, integers for floats and floats for integers, one fixed id on every
// reply, and idle connections closed by the server. Real loopback TCP; the
// server is a thread playing the cycler with the codec's request framer.
// tests/interop runs the same against a server written in Python.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <future>
#include <thread>

#include "fake_cycler.h"
#include "macnet/client.h"

namespace hilstand::macnet {
namespace {

using namespace std::chrono_literals;
using ::testing::HasSubstr;
using hilstand::testing::default_result;
using hilstand::testing::FakeCycler;
using hilstand::testing::FdPeer;
using hilstand::testing::TcpListener;

ClientOptions fast_options() {
  ClientOptions o;
  o.reply_timeout = 500ms;
  o.reconnect.max_attempts = 2;
  o.sleep = [](transport::Timeout) {};
  return o;
}

NowFn steady() {
  return [] { return std::chrono::steady_clock::now(); };
}

// The result with its keys in reverse order, extra keys, whole floats written
// as integers and integers written as floats, pretty-printed over several
// lines (ordered_json keeps the order written).
std::string unusual_reply(const Json& id, const Json& result) {
  nlohmann::ordered_json r;
  std::vector<std::pair<std::string, Json>> fields;
  for (auto it = result.begin(); it != result.end(); ++it) fields.emplace_back(it.key(), it.value());
  r["Extra"] = {{"Note", "a } and a { and \"}\" inside"}, {"List", {1, {2.5, nullptr}}}};
  for (auto it = fields.rbegin(); it != fields.rend(); ++it) {
    Json v = it->second;
    if (v.is_number_integer()) v = static_cast<double>(v.get<std::int64_t>());  // Stat 2.0, FClass 4.0
    else if (v.is_number_float() && v.get<double>() == std::floor(v.get<double>())) v = v.get<std::int64_t>();  // -30
    r[it->first] = v;
  }
  nlohmann::ordered_json envelope;
  envelope["id"] = id;
  envelope["result"] = r;
  envelope["jsonrpc"] = "2.0";
  return envelope.dump(2) + "\r\n";
}

TEST(AnyMacNetServer, ReadsPrettyPrintedReorderedRepliesWithExtraKeysAndNumbersOfEitherKind) {
  TcpListener listener;
  FakeCycler cycler([](const Request& r, int) { return unusual_reply(r.id, default_result(r)); });
  cycler.serve_tcp(listener);
  MacNetClient client(transport::make_stream(listener.uri()), steady(), fast_options());

  const auto info = client.system_info();
  ASSERT_TRUE(info.ok()) << info.message;
  EXPECT_EQ(info.value.test_channels, 8);  // 8.0 on the wire
  const auto ch = client.channel_readings(3);
  ASSERT_TRUE(ch.ok()) << ch.message;
  EXPECT_EQ(ch.value.stat, 2);
  EXPECT_EQ(ch.value.rf2, 128);
  EXPECT_DOUBLE_EQ(ch.value.current_a, -30.0);  // -30 on the wire
  EXPECT_DOUBLE_EQ(ch.value.voltage_v, 22.2);
  const auto aux = client.aux_readings(3);
  ASSERT_TRUE(aux.ok()) << aux.message;
  EXPECT_THAT(aux.value.values, ::testing::ElementsAre(11.1, 11.05, -30.4));
  const auto limits = client.set_safety_limits(3, SafetyLimits{});
  ASSERT_TRUE(limits.ok()) << limits.message;
  EXPECT_EQ(client.counters().bad_frames_dropped, 0u);
  EXPECT_EQ(client.counters().timeouts, 0u);
}

TEST(AnyMacNetServer, AResultWrittenAsAFloatStillCounts) {
  // "Result": 3.0 on (6,8) is the cycler's "sent too fast", not an OK.
  TcpListener listener;
  FakeCycler cycler([](const Request& r, int) {
    Json res = default_result(r);
    if (r.params.value("FNum", 0) == 8) res["Result"] = 3.0;
    return encode_result(r.id, res);
  });
  cycler.serve_tcp(listener);
  MacNetClient client(transport::make_stream(listener.uri()), steady(), fast_options());
  SetPoint sp;
  sp.current_a = 1.0;
  const auto r = client.set_direct_output(0, sp);
  EXPECT_EQ(r.status, CallStatus::kTooFast) << r.message;
  EXPECT_EQ(r.result_code, 3);
}

TEST(AnyMacNetServer, AnEchoedFClassOfAnotherValueIsStillRefusedWhenWrittenAsAFloat) {
  TcpListener listener;
  FakeCycler cycler([](const Request& r, int) {
    Json res = default_result(r);
    res["Chan"] = 2.0;  // asked for 3
    return encode_result(r.id, res);
  });
  cycler.serve_tcp(listener);
  MacNetClient client(transport::make_stream(listener.uri()), steady(), fast_options());
  const auto ch = client.channel_readings(3);
  EXPECT_EQ(ch.status, CallStatus::kBadReply);
  EXPECT_THAT(ch.message, HasSubstr("the reply is for Chan 2.0"));
}

TEST(AnyMacNetServer, AStatusCodeWithAFractionIsABadReplyNamingIt) {
  TcpListener listener;
  FakeCycler cycler([](const Request& r, int) {
    Json res = default_result(r);
    res["Stat"] = 2.5;
    return encode_result(r.id, res);
  });
  cycler.serve_tcp(listener);
  MacNetClient client(transport::make_stream(listener.uri()), steady(), fast_options());
  const auto ch = client.channel_readings(0);
  EXPECT_EQ(ch.status, CallStatus::kBadReply);
  EXPECT_THAT(ch.message, HasSubstr("\"Stat\" is not an integer"));
}

// One fixed id on every reply. 5 is one the client would give a request of
// its own soon: it must not come to look like an earlier request's answer.
TEST(AnyMacNetServer, AServerWithOneFixedIdIsAnsweredPastTheIdItUses) {
  TcpListener listener;
  FakeCycler cycler([](const Request& r, int) { return unusual_reply(Json(5), default_result(r)); });
  cycler.serve_tcp(listener);
  MacNetClient client(transport::make_stream(listener.uri()), steady(), fast_options());
  for (int k = 0; k < 12; ++k) {
    const auto ch = client.channel_readings(k % 2);
    ASSERT_TRUE(ch.ok()) << "call " << k << ": " << ch.message;
  }
  // A tick's readings, (4,7) and (4,4) in one batch, go one request at a time to such a server.
  const auto [ch, aux] = client.readings_and_aux(1);
  EXPECT_TRUE(ch.ok()) << ch.message;
  EXPECT_TRUE(aux.ok()) << aux.message;
  EXPECT_EQ(client.counters().foreign_id_replies_accepted, 14u);
  EXPECT_EQ(client.counters().stale_replies_dropped, 0u);
  EXPECT_EQ(client.counters().timeouts, 0u);
  for (const auto& r : cycler.requests()) EXPECT_NE(r.id, 5) << "the client used the server's fixed id";
}

// A server thread that answers `answered` requests per connection, then closes
// it; `closed` is set each time it has.
class ClosingServer {
 public:
  ClosingServer(int answered, bool answer_last) : answered_(answered), answer_last_(answer_last) {
    thread_ = std::thread([this] {
      while (!stop_) {
        FdPeer peer = listener_.accept(20ms);
        if (peer.valid()) serve(peer);
      }
    });
  }
  ~ClosingServer() {
    stop_ = true;
    thread_.join();
  }
  std::string uri() const { return listener_.uri(); }
  // Waits until the server has closed `n` connections in all.
  bool wait_closed(int n, std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (closed_ < n) {
      if (std::chrono::steady_clock::now() > deadline) return false;
      std::this_thread::sleep_for(2ms);
    }
    return true;
  }

 private:
  void serve(FdPeer& peer) {
    RequestFramer framer;
    int seen = 0;
    std::string bytes;
    while (!stop_) {
      bytes.clear();
      if (!peer.read_some(bytes, 20ms)) return;
      framer.feed(bytes);
      for (auto f = framer.next(); f.status != FrameStatus::kNeedMore; f = framer.next()) {
        const auto parsed = parse_request(f.text);
        if (!parsed.ok()) continue;
        ++seen;
        if (seen < answered_ || answer_last_) peer.write_all(unusual_reply(1987, default_result(*parsed.value)));
        if (seen == answered_) {
          peer.reset();
          ++closed_;
          return;
        }
      }
    }
  }

  TcpListener listener_;
  int answered_;
  bool answer_last_;
  std::atomic<bool> stop_{false};
  std::atomic<int> closed_{0};
  std::thread thread_;
};

TEST(AnyMacNetServer, ReconnectsWhenTheServerHasClosedAnIdleConnection) {
  ClosingServer server(/*answered=*/1, /*answer_last=*/true);  // closes each connection after one answer
  MacNetClient client(transport::make_stream(server.uri()), steady(), fast_options());
  for (int k = 0; k < 3; ++k) {
    const auto ch = client.channel_readings(0);
    ASSERT_TRUE(ch.ok()) << "call " << k << ": " << ch.message;
    ASSERT_TRUE(server.wait_closed(k + 1, 5s));
  }
  // Found closed before the second and third requests, not sent into a closed link.
  EXPECT_EQ(client.counters().closed_by_peer, 2u);
  EXPECT_EQ(client.counters().reconnects, 2u);
  EXPECT_EQ(client.counters().timeouts, 0u);
}

// A link in use that the cycler closes was lost, not idle: with
// closed_in_use_within the call says so (kLinkDown) instead of hiding it
// behind a reconnect, and the next call reconnects.
TEST(AnyMacNetServer, AConnectionClosedWhileInUseIsALostLinkWhenAskedFor) {
  ClosingServer server(/*answered=*/1, /*answer_last=*/true);
  ClientOptions o = fast_options();
  o.closed_in_use_within = 60s;
  MacNetClient client(transport::make_stream(server.uri()), steady(), o);
  ASSERT_TRUE(client.channel_readings(0).ok());
  ASSERT_TRUE(server.wait_closed(1, 5s));
  const auto lost = client.channel_readings(0);
  EXPECT_EQ(lost.status, CallStatus::kLinkDown);
  EXPECT_THAT(lost.message, ::testing::HasSubstr("closed the connection"));
  EXPECT_EQ(client.counters().closed_by_peer, 1u);
  EXPECT_EQ(client.counters().reconnects, 0u);
  EXPECT_TRUE(client.channel_readings(0).ok());  // the next call reconnects
  EXPECT_EQ(client.counters().reconnects, 1u);
}

TEST(AnyMacNetServer, AServerThatClosesBeforeAnsweringIsSaidToHaveClosedIt) {
  ClosingServer server(/*answered=*/1, /*answer_last=*/false);  // reads a request and closes without answering
  MacNetClient client(transport::make_stream(server.uri()), steady(), fast_options());
  const auto first = client.channel_readings(0);
  EXPECT_EQ(first.status, CallStatus::kLinkDown);
  EXPECT_THAT(first.message, HasSubstr("the cycler closed the connection before answering"));
  EXPECT_EQ(client.counters().timeouts, 0u);  // known at once, not after the reply timeout
}

}  // namespace
}  // namespace hilstand::macnet
