// hilstand serve and hilstand run --serve at the command line: bad arguments
// are refused with a clear message before anything is opened, and `hilstand
// serve` follows a run being written without being able to stop it.

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "child.h"
#include "db_fixture.h"
#include "http_client.h"
#include "support/shell_command.h"

namespace hilstand::web {
namespace {

using namespace std::chrono_literals;
using ::testing::HasSubstr;
using nlohmann::json;

std::string hilstand() { return testing::binary("hilstand"); }

TEST(ServeCli, BadArgumentsAreRefusedSayingWhatToWrite) {
  testing::TestDb db;
  auto r = hilstand::testing::run_shell(hilstand() + " serve --db " + db.dir() + "/missing.db");
  EXPECT_EQ(r.status, 2) << r.output;
  r = hilstand::testing::run_shell(fmt::format("{} serve --db {} --listen 0.0.0.0:0", hilstand(), db.path()));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("not a loopback address"));
  EXPECT_THAT(r.output, HasSubstr("--token-file"));
  r = hilstand::testing::run_shell(fmt::format("{} serve --db {} --listen 127.0.0.1:99999", hilstand(), db.path()));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("[HOST:]PORT"));
  const std::string short_token = db.dir() + "/token";
  std::ofstream(short_token) << "abc\n";
  r = hilstand::testing::run_shell(
      fmt::format("{} serve --db {} --listen 127.0.0.1:0 --token-file {}", hilstand(), db.path(), short_token));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("at least 16 characters"));
}

TEST(ServeCli, RunRefusesABadServeAddressBeforeOpeningAnything) {
  const hilstand::testing::TempDir tmp("hilstand-serve-cli");
  const std::string dir = tmp.path().string();
  const std::string experiment = testing::short_experiment(dir, 5, 2);
  const std::string db = dir + "/results.db";
  for (const char* bad : {"0.0.0.0:0", "nonsense", "[::1]"}) {
    const auto r = hilstand::testing::run_shell(fmt::format("{} run {} --db {} --serve '{}'", hilstand(), experiment, db, bad));
    EXPECT_EQ(r.status, 2) << bad << ": " << r.output;
    EXPECT_THAT(r.output, HasSubstr("--serve")) << bad;
    EXPECT_FALSE(std::filesystem::exists(db)) << bad << ": the database was created";
  }
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}

TEST(ServeCli, ServeFollowsARunBeingWrittenAndCannotStopIt) {
  testing::TestDb db;
  const auto run = db.begin("followed");
  db.samples(run, 1, 10);
  db.flush();
  testing::Child serve({hilstand(), "serve", "--db", db.path()}, db.dir() + "/serve.log");
  const std::string url = testing::wait_for_url(serve, 20s);
  ASSERT_FALSE(url.empty()) << serve.output();
  EXPECT_THAT(serve.output(), HasSubstr("read only"));
  const auto port = testing::url_port(url);
  auto runs = json::parse(testing::request(port, "GET", "/api/runs").body);
  ASSERT_EQ(runs["runs"].size(), 1u);
  EXPECT_EQ(runs["runs"][0]["state"], "running");  // this test's store is its writer
  EXPECT_EQ(runs["can_stop"], false);
  // Rows written now are followed.
  db.samples(run, 11, 30);
  db.flush();
  bool grew = false;
  for (int i = 0; i < 200 && !grew; ++i) {
    runs = json::parse(testing::request(port, "GET", "/api/runs").body);
    grew = runs["runs"][0].value("samples", 0) == 30;
    if (!grew) std::this_thread::sleep_for(50ms);
  }
  EXPECT_TRUE(grew) << runs.dump();
  const auto stop = testing::request(port, "POST", fmt::format("/stop?run={}", run),
                                     "X-Hilstand-Token: " + testing::url_token(url) + "\r\n");
  EXPECT_EQ(stop.status, 403);
  EXPECT_THAT(stop.body, HasSubstr("cannot stop a run"));
  serve.signal(SIGINT);
  EXPECT_EQ(serve.wait(20s), 0) << serve.output();
}

}  // namespace
}  // namespace hilstand::web

namespace hilstand::web {
namespace {

// The terminal's progress line has what the page has: the time left, the
// relay schedule (next switch, then what is across the string) and a
// detected load with its estimate. On a terminal (util-linux `script` gives
// one) a line a second: a 15 s virtual-time run with 1 ohm from 5 s.
TEST(ProgressLine, ShowsTheTimeLeftTheRelayAndADetectedLoad) {
  const hilstand::testing::TempDir tmp("hilstand-progress");
  const std::string dir = tmp.path().string();
  ::setenv("HILSTAND_STATE_DIR", (dir + "/state").c_str(), 1);
  const std::string experiment = testing::short_experiment(dir, 15, 5);
  const auto r = hilstand::testing::run_shell(
      fmt::format("script -qec '{} run {} --db {}/results.db' /dev/null", hilstand(), experiment, dir));
  ::unsetenv("HILSTAND_STATE_DIR");
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("1.0 / 15 s (14 s left  relay open, 1 ohm at 5 s)")) << r.output;
  EXPECT_THAT(r.output, HasSubstr("10.0 / 15 s (5 s left  R_p 1 ohm since 5 s)")) << r.output;
  EXPECT_THAT(r.output, ::testing::ContainsRegex("load detected at [5-9]\\.[0-9] s, R_p [01]\\.[0-9][0-9] ohm"))
      << r.output;
  std::error_code ec;
  std::filesystem::remove_all(dir, ec);
}

}  // namespace
}  // namespace hilstand::web
