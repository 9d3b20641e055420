// The live view in headless Chromium against a real `hilstand run --serve` of
// a simulated run in real time: the charts grow between two screenshots, the
// verdict shown is the database's, the Stop button without the token is
// refused (403, the run goes on) and with it stops the run safely, as Ctrl-C
// does. Screenshots are kept in <build>/test-artefacts/web/.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

#include "child.h"
#include "db_fixture.h"
#include "chromium.h"
#include "http_client.h"
#include "store/results_reader.h"

namespace hilstand::web {
namespace {

using namespace std::chrono_literals;
using ::testing::HasSubstr;
namespace fs = std::filesystem;
using testing::Chromium;

double scalar(const std::string& db, const std::string& sql) {
  const auto r = store::ResultsReader(db).query(sql);
  if (r.rows.empty()) return std::nan("");
  const auto& v = r.rows[0][0];
  if (const auto* d = std::get_if<double>(&v)) return *d;
  if (const auto* i = std::get_if<std::int64_t>(&v)) return static_cast<double>(*i);
  return std::nan("");
}
std::string text(const std::string& db, const std::string& sql) {
  const auto r = store::ResultsReader(db).query(sql);
  if (r.rows.empty()) return {};
  const auto* s = std::get_if<std::string>(&r.rows[0][0]);
  return s ? *s : std::string();
}

// The x values a chart of the page has drawn.
long points(Chromium& c, const std::string& page, const std::string& chart) {
  const auto v = c.evaluate(page, fmt::format("Number(document.querySelector('[data-chart=\"{}\"]').dataset.points)", chart));
  return v.is_number() ? v.get<long>() : -1;
}

// Clicks a run's Stop button twice (arm, then confirm) and returns the HTTP status the page got.
std::string press_stop(Chromium& c, const std::string& page, std::int64_t run) {
  const std::string button = fmt::format("document.querySelector('[data-stop-run=\"{}\"]')", run);
  EXPECT_TRUE(c.wait_for(page, button, 10s)) << "no Stop button for run " << run;
  c.evaluate(page, "document.getElementById('stop-status').removeAttribute('data-status')");
  c.evaluate(page, button + ".click()");
  c.evaluate(page, button + ".click()");
  EXPECT_TRUE(c.wait_for(page, "document.getElementById('stop-status').dataset.status", 10s));
  const auto s = c.evaluate(page, "document.getElementById('stop-status').dataset.status || ''");
  return s.is_string() ? s.get<std::string>() : std::string();
}

TEST(LiveBrowser, TheChartsGrowTheVerdictIsTheDatabasesAndStopNeedsTheToken) {
  const std::string chromium = testing::chromium_path();
  ASSERT_FALSE(chromium.empty()) << "Chromium is not installed: run tools/setup-deps (Debian package chromium) or set "
                                    "HILSTAND_CHROMIUM to its path";
  const fs::path artefacts = fs::path(HILSTAND_BINARY_DIR) / "test-artefacts" / "web";
  fs::create_directories(artefacts);
  const hilstand::testing::TempDir tmp("hilstand-live-browser");
  const std::string dir = tmp.path().string();
  const std::string db = fmt::format("{}/results.db", dir);
  ::setenv("HILSTAND_STATE_DIR", fmt::format("{}/state", dir).c_str(), 1);

  // 120 s of the flight in real time, 1 ohm from 6 s; stopped long before its end.
  const std::string experiment = testing::short_experiment(dir, 120, 6);
  testing::Child run({testing::binary("hilstand"), "run", experiment, "--db", db, "--real-time", "--quiet", "--serve",
                      "127.0.0.1:0"},
                     fmt::format("{}/hilstand.log", dir));
  const std::string url = testing::wait_for_url(run, 30s);
  ASSERT_FALSE(url.empty()) << run.output();
  const unsigned short port = testing::url_port(url);
  const std::string token = testing::url_token(url);
  const std::string base = fmt::format("http://127.0.0.1:{}", port);
  // The run is under way: its first samples are committed.
  for (int i = 0; i < 300 && !(fs::exists(db) && scalar(db, "SELECT count(*) FROM samples") >= 20); ++i) {
    std::this_thread::sleep_for(50ms);
  }
  const std::int64_t run_id = static_cast<std::int64_t>(scalar(db, "SELECT max(id) FROM runs"));
  ASSERT_EQ(run_id, 1) << run.output();

  Chromium c(chromium, fmt::format("{}/profile", dir), (artefacts / "chromium.log").string());
  const std::string page = c.open_page();
  c.navigate(page, fmt::format("{}/?run={}&token={}", base, run_id, token));
  ASSERT_TRUE(c.wait_for(page, "document.body.dataset.snapshot === '1'", 30s)) << run.output();
  ASSERT_TRUE(c.wait_for(page, "Number(document.querySelector('[data-chart=\"voltage\"]').dataset.points) > 0", 10s));

  // Two screenshots, the second once 3 s more of samples (30 at 10 Hz) are
  // drawn: every figure that grows with the samples has more points in it.
  const long v1 = points(c, page, "voltage"), s1 = points(c, page, "soc"), w1 = points(c, page, "power");
  EXPECT_GT(c.screenshot(page, artefacts / "live-1.png"), 30000u);
  ASSERT_TRUE(c.wait_for(
      page, fmt::format("Number(document.querySelector('[data-chart=\"voltage\"]').dataset.points) >= {}", v1 + 30),
      15s));
  const long v2 = points(c, page, "voltage"), s2 = points(c, page, "soc"), w2 = points(c, page, "power");
  EXPECT_GT(c.screenshot(page, artefacts / "live-2.png"), 30000u);
  EXPECT_GE(v2 - v1, 30);
  EXPECT_GT(s2, s1);
  EXPECT_GT(w2, w1);
  // No sample drawn twice: the page has no more than the database.
  EXPECT_LE(points(c, page, "voltage"), scalar(db, fmt::format("SELECT count(*) FROM samples WHERE run_id = {}", run_id)));

  // The verdict shown is the one the database has at the prediction time shown.
  ASSERT_TRUE(c.wait_for(page, "document.getElementById('run-header').dataset.verdict", 20s));
  const std::string shown = c.evaluate(page, "document.getElementById('run-header').dataset.verdict").get<std::string>();
  const double shown_t =
      std::stod(c.evaluate(page, "document.getElementById('run-header').dataset.predictionT").get<std::string>());
  const std::string stored =
      text(db, fmt::format("SELECT verdict FROM predictions WHERE run_id = {} AND pack IS NULL AND abs(time_s - {}) < "
                           "0.05 ORDER BY rowid DESC LIMIT 1",
                           run_id, shown_t));
  EXPECT_EQ(shown, stored) << "at " << shown_t << " s";
  EXPECT_THAT(std::vector<std::string>({"safe", "uncertain", "unsafe"}), ::testing::Contains(shown));

  // Without the token: the page's Stop is refused and the run goes on.
  const std::string tokenless = c.open_page();
  c.navigate(tokenless, fmt::format("{}/?run={}", base, run_id));
  ASSERT_TRUE(c.wait_for(tokenless, "document.body.dataset.snapshot === '1'", 30s));
  EXPECT_EQ(press_stop(c, tokenless, run_id), "403");
  EXPECT_THAT(c.evaluate(tokenless, "document.getElementById('stop-status').textContent").get<std::string>(),
              HasSubstr("needs the token"));
  c.screenshot(tokenless, artefacts / "live-refused.png");
  // The run goes on: until 1.5 s more of samples are committed, it is still running.
  const double before = scalar(db, fmt::format("SELECT count(*) FROM samples WHERE run_id = {}", run_id));
  double after = before;
  for (const auto deadline = std::chrono::steady_clock::now() + 10s;
       after < before + 15 && std::chrono::steady_clock::now() < deadline;) {
    std::this_thread::sleep_for(100ms);
    after = scalar(db, fmt::format("SELECT count(*) FROM samples WHERE run_id = {}", run_id));
  }
  EXPECT_GE(after, before + 15) << "the run did not go on after the refused stop";
  EXPECT_TRUE(run.running()) << run.output();
  EXPECT_EQ(text(db, fmt::format("SELECT outcome FROM runs WHERE id = {}", run_id)), "running");

  // With the token: accepted, and the run stops safely as after Ctrl-C.
  EXPECT_EQ(press_stop(c, page, run_id), "202");
  c.screenshot(page, artefacts / "live-stopped.png");
  EXPECT_EQ(run.wait(60s), 3) << run.output();  // 3: aborted by the operator
  EXPECT_EQ(text(db, fmt::format("SELECT outcome FROM runs WHERE id = {}", run_id)), "aborted");
  EXPECT_THAT(text(db, fmt::format("SELECT reason FROM runs WHERE id = {}", run_id)), HasSubstr("operator stop"));
  EXPECT_EQ(scalar(db, fmt::format("SELECT count(*) FROM events WHERE run_id = {} AND kind = 'info' AND detail = "
                                   "'stop verified: no current through the string'",
                                   run_id)),
            1.0);
  EXPECT_THAT(run.output(), HasSubstr("stop of run 1 requested from the live view"));
  ::unsetenv("HILSTAND_STATE_DIR");
  std::error_code ec;
  fs::remove_all(dir, ec);
}

}  // namespace
}  // namespace hilstand::web
