#include "transport/byte_stream.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <chrono>
#include <thread>

#include "common/error.h"
#include "support/input_error.h"
#include "loopback.h"

namespace hilstand::transport {
namespace {

using ::testing::HasSubstr;
using namespace std::chrono_literals;
using hilstand::testing::FdPeer;
using hilstand::testing::PtyPair;
using hilstand::testing::TcpListener;

std::string uri_error(const std::string& uri) {
  return hilstand::testing::input_error_of([&] { parse_link_uri(uri); });
}

TEST(LinkUri, ParsesTcp) {
  const auto u = parse_link_uri("tcp://127.0.0.1:57570");
  EXPECT_EQ(u.kind, LinkUri::Kind::kTcp);
  EXPECT_EQ(u.tcp.host, "127.0.0.1");
  EXPECT_EQ(u.tcp.port, 57570);
  EXPECT_EQ(parse_link_uri("tcp://[::1]:80").tcp.host, "::1");
}

TEST(LinkUri, ParsesSerialWithEverySettingAndDefaults) {
  const auto u = parse_link_uri("serial:///dev/ttyUSB0?baud=115200&parity=even&stop=2&flow=hardware&bits=7");
  EXPECT_EQ(u.kind, LinkUri::Kind::kSerial);
  EXPECT_EQ(u.serial.device, "/dev/ttyUSB0");
  EXPECT_EQ(u.serial.baud, 115200u);
  EXPECT_EQ(u.serial.parity, Parity::kEven);
  EXPECT_EQ(u.serial.stop_bits, StopBits::kTwo);
  EXPECT_EQ(u.serial.flow, FlowControl::kHardware);
  EXPECT_EQ(u.serial.character_size, 7u);
  SerialSettings defaults;
  defaults.baud = 19200;
  const auto d = parse_link_uri("serial:///dev/ttyS1", defaults);
  EXPECT_EQ(d.serial.baud, 19200u);
  EXPECT_EQ(d.serial.parity, Parity::kNone);
}

TEST(LinkUri, MalformedUrisSayWhatIsWrong) {
  EXPECT_THAT(uri_error("127.0.0.1:57570"), HasSubstr("missing scheme"));
  EXPECT_THAT(uri_error("udp://127.0.0.1:1"), HasSubstr("unknown scheme 'udp'"));
  EXPECT_THAT(uri_error("tcp://127.0.0.1"), HasSubstr("missing ':PORT'"));
  EXPECT_THAT(uri_error("tcp://127.0.0.1:70000"), HasSubstr("port '70000'"));
  EXPECT_THAT(uri_error("tcp://:80"), HasSubstr("missing host"));
  EXPECT_THAT(uri_error("serial://dev/ttyUSB0"), HasSubstr("three slashes"));
  EXPECT_THAT(uri_error("serial:///dev/ttyUSB0?baud=fast"), HasSubstr("baud 'fast'"));
  EXPECT_THAT(uri_error("serial:///dev/ttyUSB0?parity=mark"), HasSubstr("parity 'mark'"));
  EXPECT_THAT(uri_error("serial:///dev/ttyUSB0?speed=9600"), HasSubstr("unknown query key 'speed'"));
  // The message names the URI, so the user finds it in the config.
  EXPECT_THAT(uri_error("serial:///dev/x?stop=3"), HasSubstr("'serial:///dev/x?stop=3'"));
}

TEST(TcpStream, WritesAndReadsOverLoopback) {
  TcpListener listener;
  auto stream = make_stream(listener.uri());
  ASSERT_TRUE(stream->connect(1s).ok());
  FdPeer peer = listener.accept(1s);
  ASSERT_TRUE(peer.valid());
  ASSERT_TRUE(stream->write("ping", 1s).ok());
  std::string got;
  while (got.size() < 4 && peer.read_some(got, 1s)) {
  }
  EXPECT_EQ(got, "ping");
  ASSERT_TRUE(peer.write_all("pong"));
  std::string back;
  while (back.size() < 4) ASSERT_TRUE(stream->read_some(back, 1s).ok());
  EXPECT_EQ(back, "pong");
}

TEST(TcpStream, ReadTimeoutReturnsPromptlyAndClosesTheLink) {
  TcpListener listener;
  auto stream = make_stream(listener.uri());
  ASSERT_TRUE(stream->connect(1s).ok());
  FdPeer peer = listener.accept(1s);
  std::string got;
  const auto t0 = std::chrono::steady_clock::now();
  const IoResult r = stream->read_some(got, 50ms);
  const auto waited = std::chrono::steady_clock::now() - t0;
  EXPECT_EQ(r.status, IoStatus::kTimeout);
  EXPECT_THAT(r.message, HasSubstr(listener.uri()));
  EXPECT_FALSE(stream->is_open());
  EXPECT_LT(waited, 2s);  // generous: only that it does not hang
  EXPECT_EQ(stream->read_some(got, 50ms).status, IoStatus::kNotOpen);
  // The peer sees the close.
  std::string tail;
  EXPECT_FALSE(peer.read_some(tail, 1s));
}

TEST(TcpStream, PeerCloseIsReportedAsClosed) {
  TcpListener listener;
  auto stream = make_stream(listener.uri());
  ASSERT_TRUE(stream->connect(1s).ok());
  listener.accept(1s).reset();
  std::string got;
  EXPECT_EQ(stream->read_some(got, 1s).status, IoStatus::kClosed);
  EXPECT_FALSE(stream->is_open());
}

TEST(TcpStream, RefusedConnectionIsAnErrorNotAnException) {
  std::string uri;
  {
    TcpListener listener;
    uri = listener.uri();
  }  // closed: nothing listens on the port now
  auto stream = make_stream(uri);
  const IoResult r = stream->connect(1s);
  EXPECT_EQ(r.status, IoStatus::kError);
  EXPECT_THAT(r.message, HasSubstr("connect failed"));
  EXPECT_FALSE(stream->is_open());
}

TEST(SerialStream, WritesAndReadsOverAPseudoTerminal) {
  PtyPair pty;
  auto stream = make_stream(pty.uri("baud=115200&parity=none&stop=1&flow=none"));
  ASSERT_TRUE(stream->connect(1s).ok()) << stream->connect(1s).message;
  // Bytes a cooked tty would translate (CR, LF, ^C, 0xA0) must pass unchanged.
  const std::string binary("\xA0\x01\x01\xA2\r\n\x03\x7f", 8);
  ASSERT_TRUE(stream->write(binary, 1s).ok());
  std::string got;
  while (got.size() < binary.size() && pty.master().read_some(got, 1s)) {
  }
  EXPECT_EQ(got, binary);
  ASSERT_TRUE(pty.master().write_all("{\"id\":1}\r\n"));
  std::string back;
  while (back.size() < 10) ASSERT_TRUE(stream->read_some(back, 1s).ok());
  EXPECT_EQ(back, "{\"id\":1}\r\n");
}

TEST(SerialStream, ReadTimeoutClosesThePortAndItReopens) {
  PtyPair pty;
  auto stream = make_stream(pty.uri());
  ASSERT_TRUE(stream->connect(1s).ok());
  std::string got;
  EXPECT_EQ(stream->read_some(got, 30ms).status, IoStatus::kTimeout);
  EXPECT_FALSE(stream->is_open());
  ASSERT_TRUE(stream->connect(1s).ok());
  ASSERT_TRUE(pty.master().write_all("x"));
  EXPECT_TRUE(stream->read_some(got, 1s).ok());
  EXPECT_EQ(got, "x");
}

TEST(SerialStream, MissingDeviceIsAClearError) {
  auto stream = make_stream("serial:///dev/hilstand-no-such-tty");
  const IoResult r = stream->connect(1s);
  EXPECT_EQ(r.status, IoStatus::kError);
  EXPECT_THAT(r.message, HasSubstr("/dev/hilstand-no-such-tty"));
}

TEST(Backoff, WaitsGrowGeometricallyAndAreCapped) {
  BackoffPolicy p;
  p.first_wait = 100ms;
  p.factor = 2.0;
  p.max_wait = 500ms;
  EXPECT_EQ(backoff_wait(p, 1), 100ms);
  EXPECT_EQ(backoff_wait(p, 2), 200ms);
  EXPECT_EQ(backoff_wait(p, 3), 400ms);
  EXPECT_EQ(backoff_wait(p, 4), 500ms);
}

TEST(Backoff, ReportsEveryAttemptAndStopsAtTheBound) {
  std::string uri;
  {
    TcpListener listener;
    uri = listener.uri();
  }
  auto stream = make_stream(uri);
  BackoffPolicy p;
  p.max_attempts = 4;
  std::vector<Timeout> slept;
  std::vector<ConnectAttempt> attempts;
  const IoResult r = connect_with_backoff(
      *stream, p, [&](Timeout t) { slept.push_back(t); }, [&](const ConnectAttempt& a) { attempts.push_back(a); });
  EXPECT_EQ(r.status, IoStatus::kError);
  ASSERT_EQ(attempts.size(), 4u);
  EXPECT_EQ(attempts[0].attempt, 1);
  EXPECT_EQ(attempts[3].wait_before_next, 0ms);
  EXPECT_EQ(slept, (std::vector<Timeout>{100ms, 200ms, 400ms}));
}

TEST(Backoff, SucceedsOnceTheDeviceComesBack) {
  PtyPair pty;
  auto stream = make_stream(pty.uri());
  BackoffPolicy p;
  int calls = 0;
  const IoResult r = connect_with_backoff(*stream, p, [&](Timeout) { ++calls; },
                                          [&](const ConnectAttempt&) {});
  EXPECT_TRUE(r.ok());
  EXPECT_EQ(calls, 0);
}

}  // namespace
}  // namespace hilstand::transport
