// The live view's server over real loopback sockets, reading a real SQLite
// file that the test writes through store::ResultsStore as a run would.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <atomic>
#include <thread>

#include "db_fixture.h"
#include "http_client.h"
#include "web/server.h"

namespace hilstand::web {
namespace {

using namespace std::chrono_literals;
using ::testing::HasSubstr;
using testing::EventStream;
using testing::request;
using testing::TestDb;
using nlohmann::json;

// Under TSan everything is several times slower: the bounds here are only
// how long a test waits for what must happen, never a measurement.
constexpr auto kWait = 20s;

struct Stops {
  std::atomic<int> run_calls{0};
  std::atomic<std::int64_t> last_run{0};
  std::atomic<int> all_calls{0};
};

ServerOptions options(const TestDb& db, Stops* stops) {
  ServerOptions o;
  o.db_path = db.path();
  o.poll_interval = 20ms;
  if (stops) {
    o.stop_run = [stops](std::int64_t id) {
      stops->last_run = id;
      ++stops->run_calls;
      return true;
    };
    o.stop_all = [stops] { ++stops->all_calls; };
  }
  return o;
}

std::vector<double> sample_times(const json& rows) {
  std::vector<double> t;
  for (const auto& v : rows.at("samples").at("t")) t.push_back(v.get<double>());
  return t;
}

std::size_t count(const std::vector<SseEvent>& events, const std::string& name) {
  std::size_t n = 0;
  for (const auto& e : events) n += e.name == name;
  return n;
}

// The samples a stream has delivered so far: the snapshot's, then every rows
// event's (each event parsed once, as it comes).
class StreamedTimes {
 public:
  const std::vector<double>& operator()(const std::vector<SseEvent>& events) {
    for (; seen_ < events.size(); ++seen_) {
      const auto& e = events[seen_];
      if (e.name != "snapshot" && e.name != "rows") continue;
      for (double x : sample_times(json::parse(e.data))) t_.push_back(x);
    }
    return t_;
  }

 private:
  std::size_t seen_ = 0;
  std::vector<double> t_;
};

TEST(LiveServer, StreamsASnapshotThenOnlyTheNewRowsAsTheyAreCommitted) {
  TestDb db;
  const auto run = db.begin("growing");
  db.samples(run, 1, 10);
  db.prediction(run, 0.5, Verdict::kSafe, 0.97);
  db.flush();
  LiveServer server(options(db, nullptr));
  EventStream s(server.port(), fmt::format("/events?run={}", run));
  ASSERT_TRUE(s.wait([](auto& ev) { return count(ev, "snapshot") == 1; }, kWait)) << s.head();
  EXPECT_EQ(s.status(), 200);
  EXPECT_THAT(s.head(), HasSubstr("Content-Type: text/event-stream"));
  EXPECT_THAT(s.head(), HasSubstr("Cache-Control: no-store"));
  ASSERT_GE(s.events.size(), 2u);
  EXPECT_EQ(s.events[0].name, "overview");
  EXPECT_EQ(s.events[1].name, "snapshot");
  const json snap = json::parse(s.events[1].data);
  EXPECT_EQ(sample_times(snap).size(), 10u);
  EXPECT_EQ(snap["info"]["state"], "running");
  EXPECT_EQ(snap["predictions"]["verdict"][0], "safe");

  // Written after the stream opened: they come as rows events, once each.
  db.samples(run, 11, 25);
  db.flush();
  db.samples(run, 26, 30);
  db.flush();
  StreamedTimes times;
  ASSERT_TRUE(s.wait([&](auto& ev) { return times(ev).size() >= 30; }, kWait));
  const auto t = times(s.events);
  ASSERT_EQ(t.size(), 30u);
  for (std::size_t k = 0; k < t.size(); ++k) EXPECT_NEAR(t[k], 0.1 * static_cast<double>(k + 1), 1e-9) << k;
  // The overview follows: the latest sample's time as elapsed, the profile's end less it as remaining.
  ASSERT_TRUE(s.wait(
      [](auto& ev) {
        for (auto it = ev.rbegin(); it != ev.rend(); ++it) {
          if (it->name == "overview") return json::parse(it->data)["runs"][0].value("elapsed_s", 0.0) >= 3.0 - 1e-9;
        }
        return false;
      },
      kWait));
  json last;
  for (const auto& e : s.events) {
    if (e.name == "overview") last = json::parse(e.data);
  }
  EXPECT_DOUBLE_EQ(last["runs"][0]["remaining_s"].get<double>(), 57.0);
  EXPECT_EQ(last["runs"][0]["verdict"], "safe");
  EXPECT_DOUBLE_EQ(last["runs"][0]["p_complete"].get<double>(), 0.97);
  EXPECT_EQ(last["can_stop"], false);
}

TEST(LiveServer, ARunThatBeginsWhileServingIsFollowedFromItsFirstRow) {
  TestDb db;
  LiveServer server(options(db, nullptr));
  EventStream overview(server.port(), "/events");
  ASSERT_TRUE(overview.wait([](auto& ev) { return count(ev, "overview") == 1; }, kWait));
  EXPECT_EQ(json::parse(overview.events[0].data)["runs"].size(), 0u);
  const auto run = db.begin("late");
  db.samples(run, 1, 40);
  db.flush();
  ASSERT_TRUE(overview.wait(
      [](auto& ev) {
        const json j = json::parse(ev.back().data);
        return !j["runs"].empty() && j["runs"][0].value("samples", 0) == 40;
      },
      kWait));
  // A page opened now sees every row once.
  EventStream s(server.port(), fmt::format("/events?run={}", run));
  db.samples(run, 41, 50);
  db.flush();
  StreamedTimes times;
  ASSERT_TRUE(s.wait([&](auto& ev) { return times(ev).size() >= 50; }, kWait));
  EXPECT_EQ(times(s.events).size(), 50u);
}

TEST(LiveServer, AStopNeedsThePostAndTheTokenAndNamesARunningRun) {
  TestDb db;
  const auto done = db.begin("done");
  db.samples(done, 1, 5);
  db.store().end_run(done, RunOutcome::kCompleted, "profile done", std::chrono::system_clock::now());
  const auto run = db.begin("running");
  db.samples(run, 1, 5);
  db.flush();
  Stops stops;
  LiveServer server(options(db, &stops));
  const std::string token = server.token();
  const auto port = server.port();
  const std::string target = fmt::format("/stop?run={}", run);
  // The ended run is summarised from the database (its duration and samples), not loaded.
  const json overview = json::parse(request(port, "GET", "/api/runs").body);
  EXPECT_EQ(overview["runs"][0]["state"], "completed");
  EXPECT_DOUBLE_EQ(overview["runs"][0]["elapsed_s"].get<double>(), 0.5);
  EXPECT_EQ(overview["runs"][0]["samples"], 5);

  // No token, a wrong one of the same length, a prefix of it, in the header or the query: 403.
  std::string wrong = token;
  wrong[5] = wrong[5] == 'a' ? 'b' : 'a';
  for (const auto& [tgt, hdr] : std::vector<std::pair<std::string, std::string>>{
           {target, ""},
           {target, "X-Hilstand-Token: " + wrong + "\r\n"},
           {target, "X-Hilstand-Token: " + token.substr(0, 16) + "\r\n"},
           {target + "&token=" + wrong, ""},
           {"/stop", ""}}) {
    const auto r = request(port, "POST", tgt, hdr);
    EXPECT_EQ(r.status, 403) << tgt << " " << hdr << r.body;
    EXPECT_THAT(r.body, HasSubstr("token"));
  }
  // GET never changes anything, token or not.
  EXPECT_EQ(request(port, "GET", target + "&token=" + token).status, 405);
  EXPECT_EQ(stops.run_calls.load(), 0);
  EXPECT_EQ(stops.all_calls.load(), 0);
  EXPECT_EQ(server.stats().stop_requests_refused, 5);

  // With the token: an ended run, an unknown one and a bad id are refused; the running one stops.
  const std::string h = "X-Hilstand-Token: " + token + "\r\n";
  auto r = request(port, "POST", fmt::format("/stop?run={}", done), h);
  EXPECT_EQ(r.status, 409);
  EXPECT_THAT(r.body, HasSubstr("not running (completed)"));
  EXPECT_EQ(request(port, "POST", "/stop?run=999", h).status, 404);
  EXPECT_EQ(request(port, "POST", "/stop?run=-1", h).status, 400);
  EXPECT_EQ(stops.run_calls.load(), 0);
  r = request(port, "POST", target, h);
  EXPECT_EQ(r.status, 202) << r.body;
  EXPECT_EQ(stops.run_calls.load(), 1);
  EXPECT_EQ(stops.last_run.load(), run);
  r = request(port, "POST", target + "&token=" + token);  // the token in the query does as well
  EXPECT_EQ(r.status, 202) << r.body;
  r = request(port, "POST", "/stop", h);
  EXPECT_EQ(r.status, 202) << r.body;
  EXPECT_EQ(stops.all_calls.load(), 1);
}

TEST(LiveServer, OnlyPostStopWrites) {
  TestDb db;
  const auto run = db.begin("r");
  db.samples(run, 1, 5);
  db.flush();
  Stops stops;
  LiveServer server(options(db, &stops));
  const auto port = server.port();
  const std::string h = "X-Hilstand-Token: " + server.token() + "\r\n";
  for (const char* method : {"POST", "PUT", "DELETE", "PATCH"}) {
    for (const char* path : {"/", "/events", "/api/runs", "/api/runs/1"}) {
      const auto r = request(port, method, path, h);
      EXPECT_EQ(r.status, 405) << method << " " << path;
      EXPECT_THAT(r.head, HasSubstr("Allow: GET")) << method << " " << path;
    }
  }
  for (const char* method : {"GET", "PUT", "DELETE"}) {
    const auto r = request(port, method, fmt::format("/stop?run={}", run), h);
    EXPECT_EQ(r.status, 405) << method;
    EXPECT_THAT(r.head, HasSubstr("Allow: POST"));
  }
  EXPECT_EQ(stops.run_calls.load(), 0);
  EXPECT_EQ(stops.all_calls.load(), 0);
  // What GET does serve.
  auto page = request(port, "GET", "/");
  EXPECT_EQ(page.status, 200);
  EXPECT_THAT(page.head, HasSubstr("Content-Security-Policy: default-src 'none'"));
  EXPECT_THAT(page.body, HasSubstr("uPlot"));
  EXPECT_THAT(page.body, HasSubstr("new EventSource"));
  const auto runs = request(port, "GET", "/api/runs");
  EXPECT_EQ(runs.status, 200);
  EXPECT_EQ(json::parse(runs.body)["runs"][0]["id"], run);
  EXPECT_EQ(request(port, "GET", "/api/runs/999").status, 404);
  EXPECT_EQ(request(port, "GET", "/api/runs/x").status, 400);
  EXPECT_EQ(request(port, "GET", "/nothing").status, 404);
  EXPECT_EQ(request(port, "GET", "/events?run=999").status, 404);
}

TEST(LiveServer, BadRequestsGetAClearAnswer) {
  TestDb db;
  LiveServer server(options(db, nullptr));
  const auto port = server.port();
  {
    testing::Connection c(port);
    c.send("NOT HTTP AT ALL\r\n\r\n");
    std::string raw;
    while (c.read_some(raw, 100ms)) {
    }
    EXPECT_EQ(testing::parse_reply(raw).status, 400) << raw;
  }
  const auto big = request(port, "POST", "/stop", "", std::string(10000, 'x'));
  EXPECT_EQ(big.status, 413);
  EXPECT_EQ(request(port, "GET", "/", "Host: rebound.example:80\r\n").status, 421);
  EXPECT_EQ(request(port, "GET", "/", fmt::format("Host: localhost:{}\r\n", port)).status, 200);
}

TEST(LiveServer, AReadOnlyServerSaysItCannotStop) {
  TestDb db;
  const auto run = db.begin("r");
  db.samples(run, 1, 5);
  db.flush();
  auto o = options(db, nullptr);
  o.served_by = "hilstand serve";
  LiveServer server(o);
  const auto r = request(server.port(), "POST", fmt::format("/stop?run={}", run),
                         "X-Hilstand-Token: " + server.token() + "\r\n");
  EXPECT_EQ(r.status, 403);
  EXPECT_THAT(r.body, HasSubstr("hilstand serve only reads the database and cannot stop a run"));
  EXPECT_EQ(json::parse(request(server.port(), "GET", "/api/runs").body)["can_stop"], false);
}

TEST(LiveServer, ANonLoopbackAddressIsRefusedWithoutAToken) {
  TestDb db;
  auto o = options(db, nullptr);
  o.listen.host = "0.0.0.0";
  try {
    LiveServer server(o);
    FAIL() << "served on 0.0.0.0 without a token";
  } catch (const ServerError& e) {
    EXPECT_THAT(e.what(), HasSubstr("not a loopback address"));
    EXPECT_THAT(e.what(), HasSubstr("token"));
  }
  o.token = "short";
  EXPECT_THROW(LiveServer{o}, ServerError);
}

TEST(LiveServer, WhereEveryRequestNeedsTheTokenNothingIsServedWithoutIt) {
  TestDb db;
  auto o = options(db, nullptr);
  o.token = "0123456789abcdef0123";
  o.token_for_every_request = true;  // as on a non-loopback address; the test stays on 127.0.0.1
  LiveServer server(o);
  const auto port = server.port();
  for (const char* path : {"/", "/events", "/api/runs"}) EXPECT_EQ(request(port, "GET", path).status, 403) << path;
  EXPECT_EQ(request(port, "GET", "/api/runs?token=0123456789abcdef0124").status, 403);
  EXPECT_EQ(request(port, "GET", "/?token=0123456789abcdef0123").status, 200);
  EXPECT_EQ(request(port, "GET", "/api/runs", "X-Hilstand-Token: 0123456789abcdef0123\r\n").status, 200);
  EXPECT_EQ(server.url(), fmt::format("http://127.0.0.1:{}/?token=0123456789abcdef0123", port));
}

TEST(LiveServer, AStuckClientIsDroppedWithoutHoldingBackTheOthers) {
  TestDb db;
  const auto run = db.begin("busy");
  db.samples(run, 1, 10);
  db.flush();
  auto o = options(db, nullptr);
  o.max_client_queue_bytes = 64 * 1024;
  o.socket_send_buffer_bytes = 4096;
  LiveServer server(o);
  const std::string target = fmt::format("/events?run={}", run);
  // Never read: its receive buffer and then its queue on the server fill up.
  EventStream stuck(server.port(), target, 4096);
  EventStream good(server.port(), target);
  ASSERT_TRUE(good.wait([](auto& ev) { return count(ev, "snapshot") == 1; }, kWait));
  StreamedTimes times;
  long tick = 10;
  for (int chunk = 0; chunk < 300 && server.stats().clients_dropped == 0; ++chunk) {
    db.samples(run, tick + 1, tick + 200);
    tick += 200;
    db.flush();
    const double last_s = static_cast<double>(tick) * 0.1;
    // The reading client gets every chunk while the other one is stuck.
    ASSERT_TRUE(good.wait(
        [&](auto& ev) {
          const auto& t = times(ev);
          return !t.empty() && t.back() >= last_s - 1e-9;
        },
        kWait))
        << "chunk " << chunk;
  }
  EXPECT_EQ(server.stats().clients_dropped, 1);
  EXPECT_EQ(server.stats().sse_clients, 1);
  EXPECT_TRUE(good.open());
  // The stuck client, reading at last, finds its connection closed.
  EXPECT_TRUE(stuck.wait([](auto&) { return false; }, 5s) == false);
  EXPECT_FALSE(stuck.open());
  // And the other goes on.
  db.samples(run, tick + 1, tick + 10);
  db.flush();
  ASSERT_TRUE(good.wait([&](auto& ev) { return times(ev).size() == static_cast<std::size_t>(tick + 10); }, kWait));
}

TEST(LiveServer, ManyViewersAtOnceAllGetEveryRow) {
  TestDb db;
  const auto run = db.begin("watched");
  db.samples(run, 1, 10);
  db.flush();
  LiveServer server(options(db, nullptr));
  std::vector<std::unique_ptr<EventStream>> viewers;
  for (int i = 0; i < 20; ++i) {
    viewers.push_back(std::make_unique<EventStream>(server.port(), fmt::format("/events?run={}", run)));
  }
  db.samples(run, 11, 100);
  db.flush();
  for (auto& v : viewers) {
    StreamedTimes times;
    ASSERT_TRUE(v->wait([&](auto& ev) { return times(ev).size() >= 100; }, kWait));
    EXPECT_EQ(times(v->events).size(), 100u);
  }
  EXPECT_EQ(server.stats().sse_clients, 20);
  viewers.clear();  // closed by the clients: the server notices and forgets them
  const auto deadline = testing::Clock::now() + kWait;
  while (server.stats().sse_clients > 0 && testing::Clock::now() < deadline) std::this_thread::sleep_for(10ms);
  EXPECT_EQ(server.stats().sse_clients, 0);
  EXPECT_EQ(server.stats().clients_dropped, 0);
}

}  // namespace
}  // namespace hilstand::web
