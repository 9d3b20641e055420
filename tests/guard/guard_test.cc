// The guardian (drivers/guard): its record files, and build/bin/hilstand-guard
// as a real child process against a relay board on TCP loopback (a fake board
// in this test: it decodes the frames each connection sends, as a powered
// LCUS board would obey them).

#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <thread>

#include "guard/guard_record.h"
#include "guard/guardian.h"
#include "guard/guardian_process.h"
#include "relay/relay_bank.h"
#include "relay/relay_codec.h"
#include "transport/byte_stream.h"
#include "transport/pty.h"

#include "support/paths.h"
#include "support/temp_dir.h"

namespace hilstand::guard {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using ::testing::HasSubstr;
using hilstand::testing::TempDir;

std::string guard_binary() { return hilstand::testing::binary("hilstand-guard"); }

// A relay board on 127.0.0.1: the state of each relay as the frames of every
// connection left it, and how many connections it took.
class FakeBoard {
 public:
  FakeBoard() {
    fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    ::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a);
    ::listen(fd_, 8);
    socklen_t len = sizeof a;
    ::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &len);
    port_ = ntohs(a.sin_port);
    accept_ = std::thread([this] {
      for (;;) {
        const int c = ::accept4(fd_, nullptr, nullptr, SOCK_CLOEXEC);
        if (c < 0) return;
        ++connections_;
        {
          const std::lock_guard lock(mutex_);
          clients_.push_back(c);
        }
        readers_.emplace_back([this, c] {
          relay::RelayDecoder d;
          char buf[64];
          for (ssize_t n; (n = ::read(c, buf, sizeof buf)) > 0;) {
            d.feed(std::string_view(buf, static_cast<std::size_t>(n)));
            while (auto cmd = d.next()) {
              const std::lock_guard lock(mutex_);
              closed_[cmd->channel] = cmd->closed;
              ++commands_;
            }
          }
        });
      }
    });
  }
  ~FakeBoard() {
    ::shutdown(fd_, SHUT_RDWR);
    ::close(fd_);
    accept_.join();
    // A peer may still be connected (a guardian that outlives the test): its reader would
    // touch this board after it is gone, so each connection is shut down and its reader joined.
    {
      const std::lock_guard lock(mutex_);
      for (const int c : clients_) ::shutdown(c, SHUT_RDWR);
    }
    for (auto& t : readers_) t.join();
    for (const int c : clients_) ::close(c);
  }
  std::string uri() const { return "tcp://127.0.0.1:" + std::to_string(port_); }
  int connections() const { return connections_; }
  // As a controller would leave it: relay `ch` closed.
  void set(int ch, bool closed) {
    const std::lock_guard lock(mutex_);
    closed_[ch] = closed;
  }
  bool closed(int ch) {
    const std::lock_guard lock(mutex_);
    return closed_[ch];
  }
  int commands() {
    const std::lock_guard lock(mutex_);
    return commands_;
  }

 private:
  int fd_ = -1;
  int port_ = 0;
  std::thread accept_;
  std::vector<std::thread> readers_;
  std::vector<int> clients_;  // guarded by mutex_
  std::atomic<int> connections_{0};
  std::mutex mutex_;
  std::map<int, bool> closed_;
  int commands_ = 0;
};

template <class Pred>
bool wait_for(Pred pred, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (std::chrono::steady_clock::now() < deadline) {
    if (pred()) return true;
    std::this_thread::sleep_for(2ms);
  }
  return pred();
}

GuardianConfig config_for(const FakeBoard& board, const fs::path& record) {
  GuardianConfig c;
  c.relay_uri = board.uri();
  c.relay_channels = {1, 2};
  c.relay_ohms = {10, 5};
  c.record_path = record.string();
  c.stand = "cycler tcp://x:1 channel 1";
  c.run_id = 7;
  return c;
}

TEST(GuardRecord, RoundTripsThroughItsFile) {
  TempDir dir;
  GuardRecord r;
  r.run_id = 12;
  r.stand = "cycler tcp://10.0.0.5:57570 channel 2";
  r.lost_at = "2026-12-24T21:04:05.123Z";
  r.action = "commanded relays 1,2 open";
  r.open_ms = 1.25;
  r.ok = true;
  ASSERT_TRUE(write_record(dir.path() / "guardian-1.txt", r));
  EXPECT_FALSE(fs::exists(dir.path() / "guardian-1.txt.tmp"));
  auto all = read_records(dir.path());
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].run_id, 12);
  EXPECT_EQ(all[0].stand, r.stand);
  EXPECT_EQ(all[0].action, r.action);
  EXPECT_DOUBLE_EQ(all[0].open_ms, 1.25);
  EXPECT_TRUE(all[0].ok);
  EXPECT_FALSE(all[0].seen);
  mark_seen(dir.path() / all[0].file);
  all = read_records(dir.path());
  ASSERT_EQ(all.size(), 1u);
  EXPECT_TRUE(all[0].seen);
  EXPECT_EQ(all[0].file, "guardian-1.seen.txt");
  EXPECT_TRUE(read_records(dir.path() / "absent").empty());
}

TEST(GuardRecord, ATextWithoutARunIsNoRecord) {
  GuardRecord r;
  EXPECT_FALSE(parse_record("stand: x\n", r));
  EXPECT_FALSE(parse_record("run: twelve\n", r));
  EXPECT_TRUE(parse_record("run: 3\nok: no\n", r));
  EXPECT_FALSE(r.ok);
}

TEST(GuardianConfig, MissingPiecesAreNamed) {
  GuardianConfig c;
  c.record_path = "/tmp/x";
  EXPECT_THROW(check(c), std::invalid_argument);
  c.relay_uri = "tcp://127.0.0.1:1";
  EXPECT_THROW(check(c), std::invalid_argument);  // no channels
  c.relay_channels = {1};
  EXPECT_THROW(check(c), std::invalid_argument);  // no ohms
  c.relay_ohms = {10};
  EXPECT_NO_THROW(check(c));
  c.stop_cycler = true;
  EXPECT_THROW(check(c), std::invalid_argument);  // no cycler
}

// Told "done": it exits and writes no record; closing its link it only ever
// commands relays open (the driver's close), never closes one.
TEST(Guardian, ToldDoneItExitsWithoutARecord) {
  TempDir dir;
  FakeBoard board;
  const auto record = dir.path() / "guardian-a.txt";
  GuardianProcess g(guard_binary(), guardian_args(config_for(board, record)));
  // Its own link, up before "ready" (the board's accept may be counted a moment
  // after the guardian's connect returned).
  EXPECT_TRUE(wait_for([&] { return board.connections() == 1; }, 2000ms)) << board.connections();
  EXPECT_FALSE(g.lost());
  EXPECT_EQ(g.done(), 0);
  EXPECT_FALSE(fs::exists(record));
  EXPECT_TRUE(read_records(dir.path()).empty());
  EXPECT_FALSE(board.closed(1));
  EXPECT_FALSE(board.closed(2));
}

// The controller's end of the pipe closed without "done" (as when it is
// killed): every relay commanded open at once, and a record says so.
TEST(Guardian, WithoutDoneItOpensEveryRelayAndRecordsIt) {
  TempDir dir;
  FakeBoard board;
  const auto record = dir.path() / "guardian-b.txt";
  std::chrono::steady_clock::time_point closed_at;
  {
    GuardianProcess g(guard_binary(), guardian_args(config_for(board, record)));
    g.run_started(41);
    board.set(1, true);
    board.set(2, true);
    closed_at = std::chrono::steady_clock::now();
  }  // the pipe closes here
  ASSERT_TRUE(wait_for([&] { return !board.closed(1) && !board.closed(2); }, 500ms));
  const auto all = read_records(dir.path());
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].run_id, 41);  // the id the controller sent over the pipe
  EXPECT_TRUE(all[0].ok);
  EXPECT_THAT(all[0].action, HasSubstr("relays 1,2 open"));
  EXPECT_LT(all[0].open_ms, 500.0);
  (void)closed_at;
}

// A guardian that dies is seen by the controller without blocking.
TEST(Guardian, OneThatDiesIsSeenLost) {
  TempDir dir;
  FakeBoard board;
  GuardianProcess g(guard_binary(), guardian_args(config_for(board, dir.path() / "guardian-c.txt")));
  EXPECT_FALSE(g.lost());
  ::kill(g.pid(), SIGKILL);
  std::optional<std::string> why;
  ASSERT_TRUE(wait_for([&] { return (why = g.lost()).has_value(); }, 2000ms));
  EXPECT_THAT(*why, HasSubstr("signal 9"));
}

// Telling a guardian that has gone "done" must not kill the controller (SIGPIPE).
TEST(Guardian, DoneToAGuardianThatHasGoneIsHarmless) {
  TempDir dir;
  FakeBoard board;
  GuardianProcess g(guard_binary(), guardian_args(config_for(board, dir.path() / "guardian-e.txt")));
  ::kill(g.pid(), SIGKILL);
  ASSERT_TRUE(wait_for([&] { return g.lost().has_value(); }, 2000ms));
  g.run_started(3);  // the pipe has no reader
  EXPECT_EQ(g.done(), -SIGKILL);
}

// A board it cannot reach: it says so, and the controller's start throws with it.
TEST(Guardian, ABoardItCannotReachFailsTheStart) {
  TempDir dir;
  GuardianConfig c;
  c.relay_uri = "tcp://127.0.0.1:1";  // nothing listens on port 1
  c.relay_channels = {1};
  c.relay_ohms = {10};
  c.record_path = (dir.path() / "guardian-d.txt").string();
  c.connect_timeout = 200ms;
  try {
    GuardianProcess g(guard_binary(), guardian_args(c));
    FAIL() << "started";
  } catch (const std::runtime_error& e) {
    EXPECT_THAT(e.what(), HasSubstr("relay board tcp://127.0.0.1:1"));
  }
}

// A board on a serial line (a pseudo-terminal here): the board's side, reading
// what its one client sends, as a powered LCUS board would obey it.
class SerialBoard {
 public:
  SerialBoard() : pty_(transport::open_pty()) {}
  std::string uri() const { return "serial://" + pty_.path; }
  // Decodes what arrived within `wait`; the state of each relay as the frames left it.
  std::map<int, bool> read(std::chrono::milliseconds wait) {
    const auto deadline = std::chrono::steady_clock::now() + wait;
    for (;;) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) break;
      pollfd p{pty_.master.get(), POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
      char buf[64];
      const ssize_t n = ::read(pty_.master.get(), buf, sizeof buf);
      if (n <= 0) break;
      decoder_.feed(std::string_view(buf, static_cast<std::size_t>(n)));
      while (auto cmd = decoder_.next()) {
        state_[cmd->channel] = cmd->closed;
        ++commands_;
      }
    }
    return state_;
  }
  int commands() const { return commands_; }

 private:
  transport::Pty pty_;
  relay::RelayDecoder decoder_;
  std::map<int, bool> state_;
  int commands_ = 0;
};

// Proxy mode: the guardian is the serial board's one client. The controller's
// commands reach the board through the line the guardian offers; one for a
// relay not in the bank does not; and when the controller goes, every relay
// is opened.
TEST(Guardian, AsTheSerialBoardsOneClientItPassesOnTheControllersCommandsAndOpensEveryRelayWhenItGoes) {
  TempDir dir;
  SerialBoard board;
  GuardianConfig c;
  c.relay_uri = board.uri();
  c.relay_proxy = true;
  c.relay_channels = {1, 2};
  c.relay_ohms = {10, 5};
  c.record_path = (dir.path() / "guardian-p.txt").string();
  c.stand = "cycler tcp://x:1 channel 1";
  c.run_id = 9;
  auto g = std::make_unique<GuardianProcess>(guard_binary(), guardian_args(c));
  ASSERT_THAT(g->relay_proxy_uri(), ::testing::StartsWith("serial:///dev/pts/"));
  ASSERT_NE(g->relay_proxy_uri(), board.uri());
  // The guardian opened every relay on connecting.
  EXPECT_EQ(board.read(300ms), (std::map<int, bool>{{1, false}, {2, false}}));
  const int at_start = board.commands();
  {
    relay::RelayBankConfig bank;
    bank.channels = {{1, 10}, {2, 5}};
    relay::RelayBank controller(transport::make_stream(g->relay_proxy_uri(), transport::SerialSettings{}), bank);
    ASSERT_TRUE(controller.connect().ok());
    ASSERT_TRUE(controller.set_resistance(5).ok());
    EXPECT_EQ(board.read(300ms), (std::map<int, bool>{{1, false}, {2, true}}));
    // A frame for relay 6, not in the bank: dropped, never reaches the board.
    auto raw = transport::make_stream(g->relay_proxy_uri(), transport::SerialSettings{});
    ASSERT_TRUE(raw->connect(500ms).ok());
    const int before = board.commands();
    ASSERT_TRUE(raw->write(relay::encode_relay_command({6, true}), 500ms).ok());
    board.read(200ms);
    EXPECT_EQ(board.commands(), before);
    raw->close();
    EXPECT_GT(board.commands(), at_start);
    ASSERT_TRUE(board.read(0ms)[2]) << "relay 2 is not closed";
    // The controller is lost with relay 2 closed: its pipe to the guardian
    // closes without "done" (as when it is killed). The guardian has exited
    // when reset() returns, so what the board sees next is the guardian's
    // doing; the controller's own bank, destroyed after, writes into a line
    // that is gone.
    g.reset();
  }
  EXPECT_EQ(board.read(500ms), (std::map<int, bool>{{1, false}, {2, false}}));
  const auto all = read_records(dir.path());
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].run_id, 9);
  EXPECT_THAT(all[0].action, HasSubstr("commanded relays 1,2 open"));
  EXPECT_TRUE(all[0].ok);
}

}  // namespace
}  // namespace hilstand::guard
