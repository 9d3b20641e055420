// Reports read from a real SQLite results database written through the store's API.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <tuple>

#include <nlohmann/json.hpp>

#include "campaign_fixture.h"
#include "common/error.h"
#include "support/input_error.h"
#include "report/html_report.h"
#include "report/report_data.h"
#include "report/run_rows.h"
#include "store/results_reader.h"
#include "store/results_store.h"

namespace hilstand::report {
namespace {

namespace fs = std::filesystem;

using hilstand::testing::test_run_header;

class ReportTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() / fmt::format("hilstand-report-test-{}", ::getpid()));
    fs::create_directories(*dir_);
    db_ = new std::string((*dir_ / "results.db").string());
    testing::FixtureOptions o;
    o.rp_ohm = {testing::kNoResistor, 1.0};  // one that completes, one that reaches the cut-off
    campaign_ = new testing::FixtureCampaign(testing::write_fixture_campaign(*db_, HILSTAND_SOURCE_DIR, o));
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete campaign_;
    delete db_;
    delete dir_;
  }
  static fs::path* dir_;
  static std::string* db_;
  static testing::FixtureCampaign* campaign_;
};
fs::path* ReportTest::dir_ = nullptr;
std::string* ReportTest::db_ = nullptr;
testing::FixtureCampaign* ReportTest::campaign_ = nullptr;

TEST_F(ReportTest, ACampaignReadsEveryRunInOrderWithItsData) {
  const ReportData d = load_report_data(*db_, {{}, campaign_->campaign_id});
  ASSERT_EQ(d.runs.size(), 2u);
  EXPECT_EQ(d.campaign_name, "fixture campaign");
  const RunData& nominal = d.runs[0];
  const RunData& rp1 = d.runs[1];
  EXPECT_EQ(nominal.info.name, "fixture-nominal");
  EXPECT_EQ(nominal.samples.time_s.size(), campaign_->sample_counts[0]);
  EXPECT_EQ(rp1.samples.time_s.size(), campaign_->sample_counts[1]);
  ASSERT_EQ(nominal.estimates.size(), 2u);
  EXPECT_EQ(nominal.estimates[0].pack, 1);
  EXPECT_EQ(nominal.estimates[1].pack, 2);
  for (const PackEstimates& e : nominal.estimates) {  // each pack's own series, in time order
    EXPECT_EQ(e.time_s.size(), nominal.samples.time_s.size());
    EXPECT_EQ(e.soc.size(), e.time_s.size());
    EXPECT_TRUE(std::is_sorted(e.time_s.begin(), e.time_s.end()));
    EXPECT_LT(e.soc.back(), e.soc.front());  // a discharge
  }
  // The nominal run flies the whole 810 s plan; the 1 ohm run is cut off well before.
  EXPECT_NEAR(nominal.samples.time_s.back(), 810.0, 1e-6);
  EXPECT_FALSE(nominal.cutoff_time_s);
  ASSERT_TRUE(rp1.cutoff_time_s);
  EXPECT_LT(*rp1.cutoff_time_s, 800.0);
  EXPECT_DOUBLE_EQ(*rp1.cutoff_time_s, campaign_->cutoff_time_s[1]);
  ASSERT_TRUE(rp1.detection_time_s);
  EXPECT_GE(*rp1.detection_time_s, 200.0);
  // Measured power is V_string * i_battery; the plan's demand is there from the run's settings.
  EXPECT_EQ(nominal.power.flight_plan, campaign_->flight_plan_path);
  ASSERT_EQ(nominal.power.predicted_w.size(), nominal.samples.time_s.size());
  const std::size_t k = 3000;
  EXPECT_NEAR(nominal.power.measured_w[k], nominal.samples.string_voltage_v[k] * nominal.samples.battery_current_a[k],
              1e-9);
  // The fixture draws exactly the plan's median power (plus the parasitic), so they agree on the nominal run.
  EXPECT_NEAR(nominal.power.measured_w[k], nominal.power.predicted_w[k], 1e-6 * nominal.power.predicted_w[k]);
  EXPECT_NEAR(nominal.power.measured_wh.back(), nominal.power.predicted_wh.back(), 0.01);
  // R_p before the detection is hidden (Figs. 7-8 start at detection).
  const auto& q = rp1.parasitic;
  for (std::size_t i = 0; i < q.time_s.size(); ++i) {
    if (q.time_s[i] < *rp1.detection_time_s) {
      ASSERT_TRUE(std::isnan(q.R_p_median_ohm[i]));
    }
  }
  EXPECT_NEAR(q.R_p_median_ohm.back(), 1.0, 0.05);
}

TEST_F(ReportTest, MetricsFollowTheOutcomes) {
  const ReportData d = load_report_data(*db_, {{}, campaign_->campaign_id});
  const RunData& nominal = d.runs[0];
  const RunData& rp1 = d.runs[1];
  EXPECT_EQ(nominal.metrics.result, MissionResult::kCompleted);
  EXPECT_FALSE(nominal.metrics.eod);
  EXPECT_EQ(rp1.metrics.result, MissionResult::kCutoff);
  ASSERT_TRUE(rp1.metrics.eod);
  EXPECT_DOUBLE_EQ(rp1.metrics.eod->true_eod_s, *rp1.cutoff_time_s);
  EXPECT_EQ(rp1.metrics.eod->points.size(), rp1.predictions.time_s.size());
  // Every prediction is scored as a verdict, and the calibration pools both runs.
  const auto& v = nominal.metrics.verdicts;
  EXPECT_EQ(v.right + v.wrong + v.undecided, nominal.predictions.time_s.size());
  EXPECT_EQ(d.calibration.count, nominal.predictions.time_s.size() + rp1.predictions.time_s.size());
  EXPECT_GE(d.calibration.brier_score, 0.0);
  EXPECT_LE(d.calibration.brier_score, 1.0);
}

TEST_F(ReportTest, RunsCanBeChosenOneByOneInTheGivenOrder) {
  const auto& ids = campaign_->run_ids;
  const ReportData d = load_report_data(*db_, {{ids[1], ids[0]}, std::nullopt});
  ASSERT_EQ(d.runs.size(), 2u);
  EXPECT_EQ(d.runs[0].info.id, ids[1]);
  EXPECT_EQ(d.runs[1].info.id, ids[0]);
}

TEST_F(ReportTest, UnknownOrEmptySelectionsFailWithAClearMessage) {
  auto message = [&](const RunSelection& s, const std::string& db) {
    return hilstand::testing::input_error_of([&] { load_report_data(db, s); });
  };
  EXPECT_NE(message({{9999}, std::nullopt}, *db_).find("no run 9999"), std::string::npos);
  EXPECT_NE(message({{}, 4242}, *db_).find("no campaign 4242"), std::string::npos);
  EXPECT_NE(message({{}, std::nullopt}, *db_).find("no run selected"), std::string::npos);
  EXPECT_NE(message({{1}, std::nullopt}, (*dir_ / "missing.db").string()).find("no such results database"),
            std::string::npos);
  // A run that wrote no samples.
  const std::string empty_db = (*dir_ / "empty.db").string();
  std::int64_t id = 0;
  {
    store::ResultsStore s(empty_db);
    RunHeader h;
    h.experiment_name = "never-started";
    h.experiment_path = "x.toml";
    h.hilstand_version = "test";
    h.stand_identity = "none";
    h.started_at = std::chrono::system_clock::now();
    id = s.begin_run(h);
    s.end_run(id, RunOutcome::kFailed, "stand did not answer", h.started_at);
  }
  const std::string m = message({{id}, std::nullopt}, empty_db);
  EXPECT_NE(m.find("has no samples"), std::string::npos) << m;
  EXPECT_NE(m.find("never-started"), std::string::npos) << m;
}

std::string embedded_json(const std::string& html) {
  const std::string open = "<script id=\"report-data\" type=\"application/json\">";
  const auto a = html.find(open);
  const auto b = html.find("</script>", a);
  if (a == std::string::npos || b == std::string::npos) return {};
  return html.substr(a + open.size(), b - a - open.size());
}

TEST_F(ReportTest, TheHtmlIsSelfContainedAndEmbedsTheData) {
  const ReportData d = load_report_data(*db_, {{}, campaign_->campaign_id});
  std::ostringstream out;
  write_html_report(d, {"", "hilstand test"}, out);
  const std::string html = out.str();
  // Nothing to fetch: no external script, stylesheet, image or font, and a CSP that forbids it anyway.
  EXPECT_EQ(html.find("<script src"), std::string::npos);
  EXPECT_EQ(html.find("<link"), std::string::npos);
  EXPECT_EQ(html.find("url(http"), std::string::npos);
  EXPECT_NE(html.find("default-src 'none'"), std::string::npos);
  EXPECT_NE(html.find("var uPlot="), std::string::npos);        // the library, inlined
  EXPECT_NE(html.find("The MIT License (MIT)"), std::string::npos);  // with its licence
  const auto j = nlohmann::json::parse(embedded_json(html));
  ASSERT_EQ(j["runs"].size(), 2u);
  EXPECT_EQ(j["runs"][0]["samples"]["t"].size(), campaign_->sample_counts[0]);
  EXPECT_EQ(j["runs"][1]["samples"]["v1"].size(), campaign_->sample_counts[1]);
  EXPECT_EQ(j["runs"][1]["metrics"]["result"], "cut-off");
  EXPECT_DOUBLE_EQ(j["metrics"]["alpha"].get<double>(), 0.2);
  EXPECT_EQ(j["runs"][0]["info"]["name"], "fixture-nominal");
  // The packs in words, from the run's record (the page shows this text).
  const std::string battery = j["runs"][0]["info"]["battery"];
  EXPECT_THAT(battery, ::testing::MatchesRegex("B1 edge540-pack.toml \\(q_max [0-9]+ C, R_s 0.0[0-9]{3} ohm\\), "
                                               "B2 edge540-pack.toml .*; initial SOC 1"));
  EXPECT_EQ(j["runs"][0]["info"]["settings"]["record_version"], 1);
}

TEST_F(ReportTest, TextThatLooksLikeMarkupCannotCloseTheDataBlock) {
  ReportData d = load_report_data(*db_, {{campaign_->run_ids[0]}, std::nullopt});
  d.runs[0].info.reason = "</script><script>alert(1)</script>";
  std::ostringstream out;
  write_html_report(d, {}, out);
  const auto j = nlohmann::json::parse(embedded_json(out.str()));
  EXPECT_EQ(j["runs"][0]["info"]["reason"], "</script><script>alert(1)</script>");
}

// A completed run whose replayed profile is not the flight its plan describes
// (600 s against the sample plan's 810 s) is a warning in the report; one of
// the plan's length and energy is not, nor is a run a cut-off ended early.
TEST(ReportReplay, AProfileThatIsNotThePlansFlightIsAWarning) {
  const fs::path dir = fs::temp_directory_path() / fmt::format("hilstand-report-replay-{}", ::getpid());
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string db_path = (dir / "results.db").string();
  const std::string plan = std::string(HILSTAND_SOURCE_DIR) + "/profiles/flightplans/edge540-sample.toml";
  std::vector<std::int64_t> ids;
  {
    store::ResultsStore db(db_path);
    // (length s, string W at 20 A, ended by a cut-off)
    for (const auto& [length_s, string_w, cutoff] :
         {std::tuple{600.0, 800.0, false}, std::tuple{810.0, 732.0, false}, std::tuple{300.0, 800.0, true}}) {
      RunHeader h = test_run_header(fmt::format("run-{:.0f}s", length_s));
      h.settings_json = nlohmann::json{{"flight_plan_path", plan}}.dump();
      const std::int64_t id = db.begin_run(h);
      for (int k = 0; k <= static_cast<int>(length_s * 10); ++k) {
        SampleRow row;
        row.time_s = 0.1 * k;
        row.set_current_a = 20;
        row.battery_current_a = 20;
        row.string_voltage_v = string_w / 20;
        row.pack_voltage_v[0] = row.pack_voltage_v[1] = row.string_voltage_v / 2;
        db.add_sample(id, row);
      }
      if (cutoff) db.add_event(id, {length_s, EventKind::kCutoff, "pack 1 at 17 V"});
      db.end_run(id, RunOutcome::kCompleted, "done", h.started_at + std::chrono::seconds(900));
      ids.push_back(id);
    }
  }
  const ReportData d = load_report_data(db_path, {ids, std::nullopt});
  std::vector<std::string> about_replay;
  for (const auto& w : d.warnings) {
    if (w.find("replayed profile") != std::string::npos) about_replay.push_back(w);
  }
  ASSERT_EQ(about_replay.size(), 1u) << ::testing::PrintToString(d.warnings);
  EXPECT_NE(about_replay[0].find("run-600s"), std::string::npos) << about_replay[0];
  EXPECT_NE(about_replay[0].find("lasts 600.0 s and the flight plan the prognoser predicts with 810.0 s"),
            std::string::npos)
      << about_replay[0];
  fs::remove_all(dir);
}

// A pack that first reads in the middle of a run gets its series from the
// first row on, NaN until it reads; packs no row has get none beyond B1 and B2.
TEST(ReportSamples, EachPackHasASeriesAsLongAsTheRunNaNWhereItDidNotRead) {
  const fs::path dir = fs::temp_directory_path() / fmt::format("hilstand-report-samples-{}", ::getpid());
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string db_path = (dir / "results.db").string();
  std::int64_t three = 0, one = 0;
  {
    store::ResultsStore db(db_path);
    const RunHeader h = test_run_header("late-pack");
    three = db.begin_run(h);
    one = db.begin_run(h);
    for (int k = 0; k < 5; ++k) {
      SampleRow row;
      row.time_s = 0.1 * k;
      row.pack_voltage_v[0] = 20.0 + k;
      db.add_sample(one, row);
      row.pack_voltage_v[1] = 21.0 + k;
      if (k >= 3) row.pack_voltage_v[2] = 22.0 + k;
      db.add_sample(three, row);
    }
  }
  store::ResultsReader reader(db_path);
  const SampleSeries s = read_samples(reader, three);
  ASSERT_EQ(s.time_s.size(), 5u);
  ASSERT_EQ(s.pack_voltage_v.size(), 3u);
  for (const auto& v : s.pack_voltage_v) EXPECT_EQ(v.size(), 5u);
  EXPECT_DOUBLE_EQ(s.pack_voltage_v[0][4], 24.0);
  EXPECT_DOUBLE_EQ(s.pack_voltage_v[1][0], 21.0);
  for (int k = 0; k < 3; ++k) EXPECT_TRUE(std::isnan(s.pack_voltage_v[2][k])) << k;
  EXPECT_DOUBLE_EQ(s.pack_voltage_v[2][3], 25.0);
  EXPECT_DOUBLE_EQ(s.pack_voltage_v[2][4], 26.0);

  const SampleSeries single = read_samples(reader, one);
  ASSERT_EQ(single.pack_voltage_v.size(), 2u);
  EXPECT_DOUBLE_EQ(single.pack_voltage_v[0][2], 22.0);
  for (double v : single.pack_voltage_v[1]) EXPECT_TRUE(std::isnan(v));
  fs::remove_all(dir);
}

// A load that comes and goes: the live analysis records each
// episode's rows with its number; the report shows every episode's estimate
// and span, in the runs table and the run's header, and one median line each.
TEST(ReportEpisodes, EachEpisodeOfAParasiticLoadIsShownWithItsOwnEstimate) {
  const fs::path dir = fs::temp_directory_path() / fmt::format("hilstand-report-episodes-{}", ::getpid());
  fs::remove_all(dir);
  fs::create_directories(dir);
  const std::string db_path = (dir / "results.db").string();
  const std::int64_t id = testing::write_two_load_run(db_path);
  const ReportData d = load_report_data(db_path, {{id}, std::nullopt});
  ASSERT_EQ(d.runs.size(), 1u);
  const auto& e = d.runs[0].episodes;
  ASSERT_EQ(e.size(), 2u);
  EXPECT_EQ(e[0].episode, 1);
  EXPECT_NEAR(e[0].first_time_s, 20.0, 1e-9);
  EXPECT_NEAR(e[0].last_time_s, 40.0, 1e-9);
  ASSERT_TRUE(e[0].R_p_ohm.has_value());
  EXPECT_NEAR(*e[0].R_p_ohm, 5.4, 1e-9);  // the episode's last median, not the run's
  EXPECT_EQ(e[1].episode, 2);
  EXPECT_NEAR(e[1].first_time_s, 60.0, 1e-9);
  EXPECT_NEAR(*e[1].R_p_ohm, 10.0, 1e-9);

  std::ostringstream out;
  write_html_report(d, {}, out);
  const std::string html = out.str();
  const auto j = nlohmann::json::parse(embedded_json(html));
  ASSERT_EQ(j["runs"][0]["episodes"].size(), 2u);
  EXPECT_EQ(j["runs"][0]["episodes"][1]["episode"], 2);
  EXPECT_DOUBLE_EQ(j["runs"][0]["episodes"][1]["r_p"].get<double>(), 10.0);
  EXPECT_EQ(j["runs"][0]["parasitic"]["episode"].size(), j["runs"][0]["parasitic"]["t"].size());
  EXPECT_NE(html.find("R_p per episode"), std::string::npos);         // the runs table's column
  EXPECT_NE(html.find("running median, episode"), std::string::npos);  // one median line per episode
  fs::remove_all(dir);
}

TEST(Decimation, KeepsEveryPointOfAShortSeriesAndThePeaksOfALongOne) {
  std::vector<double> y(100000);
  for (std::size_t i = 0; i < y.size(); ++i) y[i] = std::sin(static_cast<double>(i) / 500.0);
  y[54321] = 50;   // a spike
  y[12345] = -50;  // a dip
  EXPECT_EQ(decimation_indices({&y}, 200000).size(), y.size());
  const auto idx = decimation_indices({&y}, 4000);
  EXPECT_LE(idx.size(), 4000u);
  EXPECT_GT(idx.size(), 2000u);
  EXPECT_TRUE(std::is_sorted(idx.begin(), idx.end()));
  EXPECT_NE(std::find(idx.begin(), idx.end(), 54321u), idx.end());
  EXPECT_NE(std::find(idx.begin(), idx.end(), 12345u), idx.end());
  EXPECT_EQ(idx.front(), 0u);
  EXPECT_EQ(idx.back(), y.size() - 1);
}

}  // namespace
}  // namespace hilstand::report
