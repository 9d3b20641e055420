// hilstand reprocess on a real stored run (made by `hilstand run` on the
// simulated stand): a new analysis beside the live one, the live rows
// untouched, the run's own settings reproducing the live analysis exactly,
// and each setting moving the result the way it should; reports, metrics,
// export and show pick an analysis.

#include <gmock/gmock.h>
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <filesystem>
#include <fstream>
#include <regex>

#include "../report/real_campaign.h"
#include "support/temp_dir.h"
#include "analysis/run_settings.h"
#include "common/error.h"
#include "store/results_reader.h"
#include "store/sqlite.h"

namespace hilstand::analysis {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using testing::hilstand_binary;
using testing::run_command;

// Every row of one analysis's table, in insertion order, as text: equal strings, equal rows.
std::string dump(const std::string& db_path, const std::string& table, std::int64_t analysis_id) {
  store::Database db(db_path, store::OpenMode::kReadOnly);
  store::Statement s(db, fmt::format("SELECT * FROM {} WHERE analysis_id = ? ORDER BY rowid", table), "dumping");
  s.bind(1, analysis_id);
  std::string out;
  while (s.step()) {
    for (int i = 0; i < s.column_count(); ++i) {
      if (s.column_name(i) == "analysis_id") continue;
      out += store::format_value(s.column_value(i)) + ",";
    }
    out += "\n";
  }
  return out;
}

std::int64_t count(const std::string& db_path, const std::string& sql) {
  store::Database db(db_path, store::OpenMode::kReadOnly);
  return db.scalar_int(sql, "counting");
}

struct Bounds {
  double t, min, median, max;
};
std::vector<Bounds> predictions(const std::string& db_path, std::int64_t analysis_id) {
  store::Database db(db_path, store::OpenMode::kReadOnly);
  store::Statement s(db,
                     "SELECT time_s, soc_eom_min, soc_eom_median, soc_eom_max FROM predictions "
                     "WHERE analysis_id = ? ORDER BY time_s",
                     "reading predictions");
  s.bind(1, analysis_id);
  std::vector<Bounds> out;
  while (s.step()) out.push_back({s.column_double(0), s.column_double(1), s.column_double(2), s.column_double(3)});
  return out;
}

class ReprocessTest : public ::testing::Test {
 protected:
  void make_run(double profile_s, std::optional<double> rp_ohm, const std::string& extra_toml = "") {
    run_ = testing::run_real_campaign(fs::path(dir_.file("run")), profile_s, {rp_ohm}, 30, extra_toml);
    ASSERT_EQ(run_.exit_status, 0) << run_.log;
    db_ = run_.db_path;
  }
  std::string file(const std::string& name, const std::string& text) {
    const std::string path = dir_.file(name);
    std::ofstream(path) << text;
    return path;
  }
  int reprocess(const std::string& args, std::string* out = nullptr) {
    return run_command(fmt::format("'{}' reprocess 1 --db '{}' {}", hilstand_binary(), db_, args), out);
  }

  hilstand::testing::TempDir dir_;
  testing::RealCampaign run_;
  std::string db_;
};

TEST_F(ReprocessTest, ANarrowerBoundGivesANewAnalysisWithNarrowerPredictionsAndLeavesTheLiveOneAlone) {
  make_run(120, 5.0);  // 5 ohm from 30 s: a detection, parasitic estimates, 5 predictions
  const std::int64_t live = store::ResultsReader(db_).find_analysis(1, "").id;
  std::map<std::string, std::string> before;
  for (const char* t : {"estimates", "predictions", "parasitic_estimates", "events"}) before[t] = dump(db_, t, live);
  const std::int64_t samples = count(db_, "SELECT COUNT(*) FROM samples");
  const std::string run_events = count(db_, "SELECT COUNT(*) FROM events WHERE analysis_id IS NULL") > 0 ? "y" : "n";
  ASSERT_FALSE(before["predictions"].empty());
  ASSERT_FALSE(before["parasitic_estimates"].empty());

  std::string out;
  ASSERT_EQ(reprocess(fmt::format("--prognoser '{}'", file("b20.toml", "[prognoser]\nload_bound_fraction = 0.2\n"
                                                                       "completion_samples = 200\n")),
                      &out),
            0)
      << out;
  EXPECT_THAT(out, HasSubstr("'b20' written"));
  ASSERT_EQ(reprocess(fmt::format("--prognoser '{}'", file("b30.toml", "[prognoser]\nload_bound_fraction = 0.3\n"
                                                                       "completion_samples = 200\n")),
                      &out),
            0)
      << out;

  // The live analysis and the samples are as the run left them.
  for (const auto& [t, rows] : before) EXPECT_EQ(dump(db_, t, live), rows) << t;
  EXPECT_EQ(count(db_, "SELECT COUNT(*) FROM samples"), samples);
  EXPECT_EQ(run_events, "y");

  store::ResultsReader reader(db_);
  const auto analyses = reader.list_analyses(1);
  ASSERT_EQ(analyses.size(), 3u);
  EXPECT_EQ(analyses[0].kind, AnalysisKind::kLive);
  EXPECT_EQ(analyses[1].name, "b20");
  EXPECT_EQ(analyses[2].name, "b30");
  // A re-analysis's settings are the run's record with the file's changes:
  // one shape, read back by the same reader as the run's own.
  const records::RunRecord b20_record = records::read_run_record(analyses[1].settings_json, "b20");
  EXPECT_THAT(b20_record.absent, ::testing::IsEmpty());
  EXPECT_EQ(b20_record.prognoser.load_bound_fraction, 0.2);
  EXPECT_EQ(b20_record.prognoser.completion_samples, 200u);
  EXPECT_THAT(b20_record.prognoser_file, HasSubstr("b20.toml"));
  const records::RunRecord own = records::read_run_record(store::ResultsReader(db_).run(1).settings_json, "run 1");
  EXPECT_EQ(b20_record.name, own.name);
  EXPECT_EQ(b20_record.packs.size(), own.packs.size());
  EXPECT_EQ(settings_from_run(analyses[1].settings_json, "b20").load_bound_fraction, 0.2);
  const auto b20 = predictions(db_, analyses[1].id), b30 = predictions(db_, analyses[2].id),
             lv = predictions(db_, live);
  ASSERT_EQ(b20.size(), b30.size());
  ASSERT_EQ(b20.size(), lv.size());
  for (std::size_t k = 0; k < b20.size(); ++k) {
    SCOPED_TRACE(fmt::format("prediction at {} s", b20[k].t));
    // +-20 % on the demand: the SOC at the end of the mission spreads less,
    // inside the +-30 % bounds, around the same median (the median load case).
    EXPECT_LT(b20[k].max - b20[k].min, 0.8 * (b30[k].max - b30[k].min));
    EXPECT_GE(b20[k].min, b30[k].min);
    EXPECT_LE(b20[k].max, b30[k].max);
    EXPECT_DOUBLE_EQ(b20[k].median, b30[k].median);
    // 30 % is the run's own bound: the same bounds as live (only the probability's sample count differs).
    EXPECT_DOUBLE_EQ(b30[k].min, lv[k].min);
    EXPECT_DOUBLE_EQ(b30[k].max, lv[k].max);
  }
  // The estimator does not depend on the load bound.
  EXPECT_EQ(dump(db_, "estimates", analyses[1].id), before["estimates"]);
}

TEST_F(ReprocessTest, TheRunsOwnSettingsReproduceTheLiveAnalysisRowForRow) {
  make_run(90, 5.0);
  std::string out;
  ASSERT_EQ(reprocess("--name same", &out), 0) << out;  // no prognoser file: the run's settings as they were
  store::ResultsReader reader(db_);
  const std::int64_t live = reader.find_analysis(1, "live").id, same = reader.find_analysis(1, "same").id;
  for (const char* t : {"estimates", "predictions", "parasitic_estimates", "events"}) {
    const std::string a = dump(db_, t, live);
    EXPECT_FALSE(a.empty()) << t;
    EXPECT_EQ(dump(db_, t, same), a) << t;
  }
}

// Loads that come and go: 5 ohm from 20 to 50 s, then 10 ohm from
// 70 to 100 s. A re-analysis with the run's own settings finds the same two
// episodes as the live one, row for row, and a stricter debounce still two.
TEST_F(ReprocessTest, ARunWithTwoLoadsIsReanalysedIntoTheSameTwoEpisodes) {
  make_run(120, std::nullopt,
           "[[parasitic]]\nat = { value = 20, unit = \"s\" }\nresistance = { value = 5, unit = \"ohm\" }\n"
           "until = { value = 50, unit = \"s\" }\n"
           "[[parasitic]]\nat = { value = 70, unit = \"s\" }\nresistance = { value = 10, unit = \"ohm\" }\n"
           "until = { value = 100, unit = \"s\" }\n");
  std::string out;
  ASSERT_EQ(reprocess("--name same", &out), 0) << out;
  const std::string debounce = file("debounce.toml", "[prognoser]\ndetection_debounce = 12\n");
  ASSERT_EQ(reprocess(fmt::format("--prognoser '{}' --name debounce12", debounce), &out), 0) << out;
  store::ResultsReader reader(db_);
  const std::int64_t live = reader.find_analysis(1, "live").id, same = reader.find_analysis(1, "same").id,
                     slow = reader.find_analysis(1, "debounce12").id;
  EXPECT_EQ(dump(db_, "parasitic_estimates", same), dump(db_, "parasitic_estimates", live));
  for (std::int64_t a : {live, same, slow}) {
    SCOPED_TRACE(::testing::Message() << "analysis " << a);
    EXPECT_EQ(count(db_, fmt::format("SELECT COUNT(*) FROM parasitic_episodes WHERE analysis_id = {}", a)), 2);
    EXPECT_EQ(count(db_, fmt::format("SELECT COUNT(*) FROM parasitic_episodes WHERE analysis_id = {} AND episode = 1 "
                                     "AND first_time_s >= 20 AND last_time_s <= 53 AND ABS(R_p_ohm - 5) < 0.25", a)),
              1);
    EXPECT_EQ(count(db_, fmt::format("SELECT COUNT(*) FROM parasitic_episodes WHERE analysis_id = {} AND episode = 2 "
                                     "AND first_time_s >= 70 AND last_time_s <= 103 AND ABS(R_p_ohm - 10) < 0.5", a)),
              1);
    EXPECT_EQ(count(db_, fmt::format("SELECT COUNT(*) FROM events WHERE analysis_id = {} AND kind = 'detection'", a)), 4);  // two starts, two ends
  }
}

TEST_F(ReprocessTest, ThresholdAndSeriesResistanceMoveTheResultTheWayTheyShould) {
  make_run(90, 5.0);  // about 8 A through 5 ohm: detected at 0.5 A, never at 20 A
  ASSERT_EQ(reprocess(fmt::format("--prognoser '{}'", file("deaf.toml", "[prognoser]\ndetection_threshold = "
                                                                        "{ value = 20, unit = \"A\" }\n"
                                                                        "completion_samples = 0\n"))),
            0);
  // Twice the identified series resistance: under load the model puts more of the
  // measured voltage drop on R_s, so it infers a higher open-circuit voltage, a higher SOC.
  ASSERT_EQ(reprocess(fmt::format("--prognoser '{}'",
                                  file("rs2.toml", "[prognoser]\ncompletion_samples = 0\n"
                                                   "[[pack]]\nR_s = { value = 38, unit = \"mohm\" }\n"
                                                   "[[pack]]\nR_s = { value = 42, unit = \"mohm\" }\n"))),
            0);
  store::ResultsReader reader(db_);
  const auto live = reader.find_analysis(1, ""), deaf = reader.find_analysis(1, "deaf"),
             rs2 = reader.find_analysis(1, "rs2");
  ASSERT_TRUE(live.first_detection_time_s.has_value());
  EXPECT_GT(*live.first_detection_time_s, 30.0);
  EXPECT_FALSE(deaf.first_detection_time_s.has_value());
  EXPECT_EQ(deaf.parasitic_count, 0);
  ASSERT_TRUE(rs2.final_soc && live.final_soc);
  EXPECT_GT(*rs2.final_soc, *live.final_soc + 0.02);
  EXPECT_THAT(rs2.settings_json, HasSubstr("\"R_s_ohm\":0.042"));
}

TEST_F(ReprocessTest, ReportMetricsExportAndShowPickAnAnalysis) {
  make_run(60, std::nullopt);
  std::string out;
  ASSERT_EQ(reprocess(fmt::format("--prognoser '{}'", file("b20.toml", "[prognoser]\nload_bound_fraction = 0.2\n"
                                                                       "completion_samples = 0\n"))),
            0);
  const std::string bin = hilstand_binary();
  ASSERT_EQ(run_command(fmt::format("'{}' show 1 --db '{}'", bin, db_), &out), 0) << out;
  EXPECT_TRUE(std::regex_search(out, std::regex(R"(\n +1 +live +live )"))) << out;
  EXPECT_TRUE(std::regex_search(out, std::regex(R"(\n +2 +b20 +reprocess )"))) << out;

  ASSERT_EQ(run_command(fmt::format("'{}' metrics 1 --db '{}' --analysis b20", bin, db_), &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("2 b20"));
  ASSERT_EQ(run_command(fmt::format("'{}' metrics 1 --db '{}'", bin, db_), &out), 0) << out;
  EXPECT_THAT(out, HasSubstr("1 live"));

  // The report embeds the chosen analysis's predictions: no probability (0 samples) in b20, one in live.
  const std::string html = dir_.file("b20.html");
  ASSERT_EQ(run_command(fmt::format("'{}' report 1 --db '{}' --analysis 2 -o '{}'", bin, db_, html), &out), 0) << out;
  std::ifstream in(html);
  std::ostringstream text;
  text << in.rdbuf();
  EXPECT_THAT(text.str(), HasSubstr("analysis 'b20'"));  // the title
  EXPECT_THAT(text.str(), HasSubstr("\"kind\":\"reprocess\""));

  ASSERT_EQ(run_command(fmt::format("'{}' export 1 --db '{}' --table predictions --analysis b20", bin, db_), &out), 0);
  const std::string b20_csv = out;
  ASSERT_EQ(run_command(fmt::format("'{}' export 1 --db '{}' --table predictions", bin, db_), &out), 0);
  EXPECT_NE(out, b20_csv);
  EXPECT_THAT(b20_csv, HasSubstr(",safe,\n"));  // probability_complete empty: not computed
  EXPECT_THAT(out, ::testing::Not(HasSubstr(",safe,\n")));

  // Unknown analyses and a second analysis of the same name are refused, saying what there is.
  EXPECT_EQ(run_command(fmt::format("'{}' report 1 --db '{}' --analysis b25 -o '{}'", bin, db_, html), &out), 2);
  EXPECT_THAT(out, HasSubstr("run 1 has no analysis 'b25'"));
  EXPECT_THAT(out, HasSubstr("2 (b20)"));
  EXPECT_EQ(reprocess(fmt::format("--prognoser '{}'", dir_.file("b20.toml")), &out), 1);
  EXPECT_THAT(out, HasSubstr("already has an analysis named 'b20'"));
  EXPECT_EQ(reprocess(fmt::format("--prognoser '{}' --name live", dir_.file("b20.toml")), &out), 2);
  EXPECT_EQ(run_command(fmt::format("'{}' reprocess 7 --db '{}'", bin, db_), &out), 2);
  EXPECT_THAT(out, HasSubstr("there is no run 7"));
}

TEST(PrognoserFileTest, EveryProblemIsReportedWithItsLine) {
  RunSettings s;
  s.packs = {{"a.toml", 1000, 0.02}, {"b.toml", 1000, 0.02}};
  try {
    apply_prognoser_text("p.toml",
                         "[prognoser]\nload_bound_fraction = 1.5\nbound = 0.2\ndetection_debounce = 0\n"
                         "[[pack]]\nq_max = { value = 5, unit = \"V\" }\n",
                         s);
    FAIL() << "accepted";
  } catch (const InputError& e) {
    const std::string m = e.what();
    EXPECT_THAT(m, HasSubstr("p.toml:2"));
    EXPECT_THAT(m, HasSubstr("bound"));
    EXPECT_THAT(m, HasSubstr("p.toml:4"));
    EXPECT_THAT(m, HasSubstr("1 [[pack]] table(s) given, but the run has 2"));
  }
  EXPECT_DOUBLE_EQ(s.load_bound_fraction, 0.3);  // nothing applied from a bad file
  apply_prognoser_text("p.toml", "[prognoser]\nprediction_interval = { value = 1, unit = \"min\" }\n"
                                 "[[pack]]\n[[pack]]\nR_s = { value = 25, unit = \"mohm\" }\n", s);
  EXPECT_DOUBLE_EQ(s.prediction_interval_s, 60.0);
  EXPECT_DOUBLE_EQ(s.packs[0].R_s_ohm, 0.02);
  EXPECT_DOUBLE_EQ(s.packs[1].R_s_ohm, 0.025);
}

// The experiment's own range (0.1 s, one sample, to 1 h): a re-analysis
// cannot ask for what a run could not.
TEST(PrognoserFileTest, APredictionIntervalOutsideTheExperimentsRangeIsRefused) {
  RunSettings s;
  s.packs.resize(1);
  for (const char* interval : {"{ value = 50, unit = \"ms\" }", "{ value = 2, unit = \"h\" }"}) {
    try {
      apply_prognoser_text("p.toml", fmt::format("[prognoser]\nprediction_interval = {}\n", interval), s);
      FAIL() << interval << " accepted";
    } catch (const InputError& e) {
      EXPECT_THAT(e.what(), HasSubstr("p.toml:2"));
      EXPECT_THAT(e.what(), HasSubstr("0.1 s (one sample) to 3600 s (1 h)"));
    }
  }
  EXPECT_DOUBLE_EQ(s.prediction_interval_s, 30.0);
}

TEST(PrognoserFileTest, TheRunsSettingsAreReadAsTheRunnerWroteThem) {
  const RunSettings s = settings_from_run(
      R"({"seed": 3, "battery": {"initial_soc": 0.9, "packs": [{"battery_path": "p.toml", "q_max_c": 2.0,
          "R_s_ohm": 0.5}]}, "flight_plan_path": "plan.toml", "safety": {"pack_min_voltage_v": 16.5},
          "prognoser": {"prediction_interval_s": 15.0, "load_bound_fraction": 0.25, "detection_threshold_a": 0.7}})",
      "run 1");
  EXPECT_EQ(s.seed, 3u);
  EXPECT_DOUBLE_EQ(s.initial_soc, 0.9);
  EXPECT_DOUBLE_EQ(s.cutoff_v, 16.5);
  EXPECT_DOUBLE_EQ(s.prediction_interval_s, 15.0);
  EXPECT_DOUBLE_EQ(s.load_bound_fraction, 0.25);
  ASSERT_EQ(s.packs.size(), 1u);
  EXPECT_DOUBLE_EQ(s.packs[0].R_s_ohm, 0.5);
  try {
    settings_from_run("{}", "db run 4");
    FAIL() << "accepted";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("db run 4"));
    EXPECT_THAT(e.what(), HasSubstr("/prognoser/prediction_interval_s"));
  }
}

}  // namespace
}  // namespace hilstand::analysis
