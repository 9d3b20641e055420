// The live view's routes (web/routes.h) without a socket: every row of the
// table in server.h, the token, the methods, the Host check and the stop
// rules, on requests written as strings. The server tests (server_test.cc)
// send the same over real sockets.

#include "web/routes.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <map>
#include <vector>

namespace hilstand::web {
namespace {

constexpr const char* kToken = "0123456789abcdef0123456789abcdef";

class RoutesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    c.db_path = "results.db";
    c.served_by = "hilstand run";
    c.token = kToken;
    c.listen_host = "127.0.0.1";
    c.port = 8080;
    c.page = &page;
    c.overview_json = [] { return std::string(R"({"runs":[]})"); };
    c.run_json = [this](std::int64_t id) -> std::optional<std::string> {
      if (!outcomes.count(id)) return std::nullopt;
      return fmt::format(R"({{"id":{}}})", id);
    };
    c.state = [this](std::int64_t id) -> std::optional<RunOutcome> {
      auto it = outcomes.find(id);
      if (it == outcomes.end()) return std::nullopt;
      return it->second;
    };
    c.stop_run = [this](std::int64_t id) {
      stopped.push_back(id);
      return id != 3;  // run 3 is running, but on another controller
    };
    c.stop_all = [this] { ++stopped_all; };
  }

  Reply get(const std::string& target, const std::string& host = "127.0.0.1:8080") {
    return route({"GET", target, "", host}, c);
  }
  Reply post(const std::string& target, const std::string& token_header = kToken) {
    return route({"POST", target, token_header, "127.0.0.1:8080"}, c);
  }

  std::string page = "<!doctype html><title>live</title>";
  std::map<std::int64_t, RunOutcome> outcomes = {
      {1, RunOutcome::kRunning}, {2, RunOutcome::kCompleted}, {3, RunOutcome::kRunning}};
  std::vector<std::int64_t> stopped;
  int stopped_all = 0;
  RouteContext c;
};

TEST_F(RoutesTest, TheReadsAnswerWithThePageTheOverviewARunOrTheStream) {
  Reply r = get("/");
  EXPECT_EQ(r.status, 200);
  EXPECT_EQ(r.body, page);
  EXPECT_EQ(r.content_type, "text/html; charset=utf-8");

  r = get("/api/runs");
  EXPECT_EQ(r.status, 200);
  EXPECT_EQ(r.content_type, "application/json");
  EXPECT_EQ(r.body, R"({"runs":[]})");

  r = get("/api/runs/2");
  EXPECT_EQ(r.status, 200);
  EXPECT_EQ(r.body, R"({"id":2})");
  EXPECT_EQ(get("/api/runs/9").status, 404);
  EXPECT_EQ(get("/api/runs/x").status, 400);

  r = get("/events?run=2");
  ASSERT_TRUE(r.stream);
  EXPECT_EQ(r.stream->path, "/events");
  EXPECT_EQ(*r.stream->param("run"), "2");

  r = get("/nothing");
  EXPECT_EQ(r.status, 404);
  EXPECT_NE(r.body.find("the page is at /"), std::string::npos);
  EXPECT_EQ(get("no-slash").status, 400);
}

TEST_F(RoutesTest, AReadThatFailsIsAServerErrorNamingTheRun) {
  c.run_json = [](std::int64_t) -> std::optional<std::string> { throw std::runtime_error("disk I/O error"); };
  const Reply r = get("/api/runs/2");
  EXPECT_EQ(r.status, 500);
  EXPECT_EQ(r.body, "reading run 2: disk I/O error");
}

TEST_F(RoutesTest, OnlyGetReadsAndOnlyPostStops) {
  Reply r = route({"POST", "/api/runs", kToken, "127.0.0.1:8080"}, c);
  EXPECT_EQ(r.status, 405);
  EXPECT_EQ(r.allow, "GET");
  r = get("/stop");
  EXPECT_EQ(r.status, 405);
  EXPECT_EQ(r.allow, "POST");
  EXPECT_TRUE(stopped.empty());
  EXPECT_EQ(stopped_all, 0);
}

TEST_F(RoutesTest, ALoopbackServerAnswersOnlyToItsOwnNames) {
  EXPECT_EQ(get("/", "127.0.0.1:8080").status, 200);
  EXPECT_EQ(get("/", "localhost:8080").status, 200);
  EXPECT_EQ(get("/", "[::1]:8080").status, 200);
  const Reply r = get("/", "attacker.example:8080");
  EXPECT_EQ(r.status, 421);
  EXPECT_NE(r.body.find("'attacker.example:8080'"), std::string::npos);
  EXPECT_EQ(get("/", "127.0.0.1:9999").status, 421);
}

TEST_F(RoutesTest, AStopNeedsTheTokenAndNamesARunningRunOfThisController) {
  Reply r = post("/stop?run=1", "");
  EXPECT_EQ(r.status, 403);
  EXPECT_EQ(r.stop, StopCount::kRefused);
  r = post("/stop?run=1", "wrong-token-wrong-token");
  EXPECT_EQ(r.status, 403);
  EXPECT_TRUE(stopped.empty());

  r = post("/stop?run=1");
  EXPECT_EQ(r.status, 202);
  EXPECT_EQ(r.stop, StopCount::kAccepted);
  EXPECT_EQ(stopped, std::vector<std::int64_t>{1});

  r = post(fmt::format("/stop?run=1&token={}", kToken), "");  // the token may come in the query
  EXPECT_EQ(r.status, 202);

  r = post("/stop?run=2");
  EXPECT_EQ(r.status, 409);
  EXPECT_EQ(r.body, "run 2 is not running (completed)");
  EXPECT_EQ(post("/stop?run=9").status, 404);
  EXPECT_EQ(post("/stop?run=-1").status, 400);
  r = post("/stop?run=3");
  EXPECT_EQ(r.status, 409);
  EXPECT_EQ(r.body, "run 3 is not run by this controller");

  r = post("/stop");
  EXPECT_EQ(r.status, 202);
  EXPECT_EQ(stopped_all, 1);
}

TEST_F(RoutesTest, AServerThatOnlyReadsRefusesEveryStopSayingWhereToStop) {
  c.stop_run = nullptr;
  c.stop_all = nullptr;
  c.served_by = "hilstand serve";
  const Reply r = post("/stop?run=1");
  EXPECT_EQ(r.status, 403);
  EXPECT_EQ(r.stop, StopCount::kRefused);
  EXPECT_NE(r.body.find("hilstand serve only reads the database"), std::string::npos);
}

TEST_F(RoutesTest, OffLoopbackEveryRequestNeedsTheTokenAndTheHostIsNotChecked) {
  c.every_request_needs_token = true;
  EXPECT_EQ(get("/", "lab-pc.example:8080").status, 403);
  EXPECT_EQ(get("/api/runs", "lab-pc.example:8080").status, 403);
  EXPECT_EQ(route({"GET", "/", kToken, "lab-pc.example:8080"}, c).status, 200);
  EXPECT_EQ(get(fmt::format("/?token={}", kToken), "lab-pc.example:8080").status, 200);
}

}  // namespace
}  // namespace hilstand::web
