// Analyses (schema version 3): every run has a live analysis made with it; a
// re-analysis is written beside it in one transaction and never changes the
// live rows; a version-2 database is migrated with its rows given to the live
// analysis.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fmt/format.h>

#include "common/error.h"
#include "store/results_reader.h"
#include "store/results_store.h"
#include "store/schema.h"
#include "support/temp_dir.h"

namespace hilstand::store {
namespace {

using ::testing::HasSubstr;

const std::chrono::system_clock::time_point kStart{std::chrono::seconds(1'800'000'000)};

RunHeader header(const std::string& name) {
  RunHeader h;
  h.experiment_name = name;
  h.experiment_path = name + ".toml";
  h.experiment_text = "text";
  h.hilstand_version = "0.1.0";
  h.stand_identity = "sim";
  h.started_at = kStart;
  h.settings_json = R"({"prognoser": {"load_bound_fraction": 0.3}, "seed": 4})";
  return h;
}

std::int64_t count(const std::string& path, const std::string& sql) {
  Database db(path, OpenMode::kReadOnly);
  return db.scalar_int(sql, "counting");
}

// A 2 s run: samples, live estimates, two predictions (unsafe from 1 s), a detection at 0.5 s.
std::int64_t write_run(ResultsStore& store) {
  const std::int64_t run = store.begin_run(header("rp5"));
  for (int i = 0; i <= 20; ++i) {
    const double t = i * 0.1;
    SampleRow s;
    s.time_s = t;
    s.pack_voltage_v[0] = 20 - t;
    s.pack_voltage_v[1] = 20 - t;
    store.add_sample(run, s);
    store.add_estimate(run, {t, 1, 0.9 - 0.01 * i, 0.01, 20 - t, 0, 0});
    if (i % 10 == 0) {
      PredictionRow p;
      p.time_s = t;
      p.soc_eom_min = 0.1;
      p.soc_eom_median = 0.2;
      p.soc_eom_max = 0.3;
      p.verdict = t >= 1.0 ? Verdict::kUnsafe : Verdict::kSafe;
      store.add_prediction(run, p);
    }
    if (t >= 0.5) store.add_parasitic(run, {t, 4.0, 5.0, 5.1});
  }
  store.add_event(run, {0.2, EventKind::kRelaySwitch, "closed 5 ohm"});
  store.add_event(run, {0.5, EventKind::kDetection, "detected"});
  store.end_run(run, RunOutcome::kCompleted, "profile done", kStart + std::chrono::seconds(2));
  return run;
}

AnalysisHeader reanalysis(std::int64_t run, const std::string& name) {
  AnalysisHeader h;
  h.run_id = run;
  h.name = name;
  h.settings_json = R"({"load_bound_fraction": 0.2})";
  h.hilstand_version = "0.2.0";
  h.created_at = kStart + std::chrono::hours(1);
  return h;
}

AnalysisRows rows_from(double soc, double first_unsafe_s) {
  AnalysisRows r;
  r.estimates.push_back({0.0, 1, soc, 0.02, 20, 0, 0});
  r.estimates.push_back({2.0, 1, soc - 0.1, 0.02, 18, 0, 0});
  PredictionRow p;
  p.time_s = first_unsafe_s;
  p.verdict = Verdict::kUnsafe;
  r.predictions.push_back(p);
  r.parasitic.push_back({1.5, 4.0, 4.8, 4.9});
  r.events.push_back({1.2, EventKind::kDetection, "detected later"});
  return r;
}

class AnalysisTest : public ::testing::Test {
 protected:
  testing::TempDir dir;
  std::string db_path = dir.file("results.db");
};

TEST_F(AnalysisTest, EveryRunGetsALiveAnalysisHoldingTheRunnersRows) {
  std::int64_t run = 0;
  {
    ResultsStore store(db_path);
    run = write_run(store);
    ASSERT_TRUE(store.live_analysis_id(run).has_value());
    EXPECT_FALSE(store.live_analysis_id(run + 1).has_value());
  }
  ResultsReader reader(db_path);
  const auto analyses = reader.list_analyses(run);
  ASSERT_EQ(analyses.size(), 1u);
  EXPECT_EQ(analyses[0].name, "live");
  EXPECT_EQ(analyses[0].kind, AnalysisKind::kLive);
  EXPECT_EQ(analyses[0].created_at_utc, format_utc(kStart));
  // The live analysis used the run's own settings: its record, whole.
  EXPECT_EQ(analyses[0].settings_json, R"({"prognoser": {"load_bound_fraction": 0.3}, "seed": 4})");
  EXPECT_EQ(analyses[0].estimate_count, 21);
  EXPECT_EQ(analyses[0].prediction_count, 3);
  EXPECT_EQ(analyses[0].parasitic_count, 16);
  EXPECT_DOUBLE_EQ(*analyses[0].first_detection_time_s, 0.5);
  // Every analysis row is keyed; the run's own events are not an analysis's.
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM estimates WHERE analysis_id IS NULL"), 0);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM events WHERE analysis_id IS NULL"), 1);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM events WHERE kind = 'detection' AND analysis_id IS NOT NULL"), 1);
}

TEST_F(AnalysisTest, AReanalysisIsAddedBesideTheLiveOneWhichStaysAsItWas) {
  std::int64_t run = 0, id = 0;
  ResultsStore store(db_path);
  run = write_run(store);
  const std::string live_before =
      "SELECT group_concat(time_s || ':' || soc, ',') FROM (SELECT time_s, soc FROM live_estimates ORDER BY rowid)";
  Database check(db_path, OpenMode::kReadOnly);
  const Value before = check.scalar(live_before, "reading");
  id = store.write_analysis(reanalysis(run, "bound20"), rows_from(0.8, 0.3));
  EXPECT_EQ(check.scalar(live_before, "reading"), before);

  ResultsReader reader(db_path);
  const auto analyses = reader.list_analyses(run);
  ASSERT_EQ(analyses.size(), 2u);
  EXPECT_EQ(analyses[0].kind, AnalysisKind::kLive);
  EXPECT_EQ(analyses[1].id, id);
  EXPECT_EQ(analyses[1].kind, AnalysisKind::kReprocess);
  EXPECT_EQ(analyses[1].hilstand_version, "0.2.0");
  EXPECT_EQ(analyses[1].estimate_count, 2);
  EXPECT_DOUBLE_EQ(*analyses[1].first_unsafe_time_s, 0.3);
  EXPECT_DOUBLE_EQ(*analyses[1].first_detection_time_s, 1.2);
  EXPECT_DOUBLE_EQ(*analyses[1].final_soc, 0.7);

  // The run's summary and `show` are the live analysis's, not a mixture.
  const auto summary = reader.list_runs().at(0);
  EXPECT_DOUBLE_EQ(*summary.first_unsafe_time_s, 1.0);
  EXPECT_DOUBLE_EQ(*summary.first_detection_time_s, 0.5);
  EXPECT_DOUBLE_EQ(*summary.rp_estimate_ohm, 5.1);
  const auto d = reader.show_run(run);
  EXPECT_EQ(d->estimate_count, 21);
  EXPECT_EQ(d->events.rows.size(), 2u);
  EXPECT_EQ(d->analyses.size(), 2u);

  // Export picks an analysis; the events are the run's and that analysis's.
  EXPECT_EQ(reader.export_table(run, ExportTable::kEstimates).rows.size(), 21u);
  EXPECT_EQ(reader.export_table(run, ExportTable::kEstimates, id).rows.size(), 2u);
  const QueryResult events = reader.export_table(run, ExportTable::kEvents, id);
  ASSERT_EQ(events.rows.size(), 2u);
  EXPECT_EQ(std::get<std::string>(events.rows[1][2]), "detected later");

  // By id or name; another run's id or an unknown name is refused with the choices.
  EXPECT_EQ(reader.find_analysis(run, "bound20").id, id);
  EXPECT_EQ(reader.find_analysis(run, std::to_string(id)).name, "bound20");
  EXPECT_EQ(reader.find_analysis(run, "").kind, AnalysisKind::kLive);
  try {
    reader.find_analysis(run, "bound25");
    FAIL() << "found";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("no analysis 'bound25'"));
    EXPECT_THAT(e.what(), HasSubstr(fmt::format("{} (bound20)", id)));
  }
}

TEST_F(AnalysisTest, ANameIsUniqueWithinARunAndNothingIsHalfWritten) {
  ResultsStore store(db_path);
  const std::int64_t run = write_run(store);
  store.write_analysis(reanalysis(run, "bound20"), rows_from(0.8, 0.3));
  try {
    store.write_analysis(reanalysis(run, "bound20"), rows_from(0.5, 0.1));
    FAIL() << "written twice";
  } catch (const StoreError& e) {
    EXPECT_THAT(e.what(), HasSubstr("already has an analysis named 'bound20'"));
  }
  try {
    store.write_analysis(reanalysis(run, "live"), rows_from(0.5, 0.1));
    FAIL() << "replaced the live analysis";
  } catch (const StoreError& e) {
    EXPECT_THAT(e.what(), HasSubstr("'live'"));
  }
  EXPECT_THROW(store.write_analysis(reanalysis(run + 7, "x"), rows_from(0.5, 0.1)), StoreError);
  // The refused ones left nothing behind: one live and one re-analysis, their estimates only.
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM analyses"), 2);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM estimates"), 23);
}

TEST_F(AnalysisTest, ARunStillRunningCannotBeReanalysed) {
  ResultsStore store(db_path);
  const std::int64_t run = store.begin_run(header("open"));
  try {
    store.write_analysis(reanalysis(run, "early"), rows_from(0.8, 0.3));
    FAIL() << "written";
  } catch (const StoreError& e) {
    EXPECT_THAT(e.what(), HasSubstr("has not ended"));
  }
}

// A version-2 database as hilstand 0.2 left it: rows keyed by run only.
void make_v2_database(const std::string& path) {
  Database v2(path, OpenMode::kReadWriteCreate);
  v2.exec(migration_sql(1), "v1 schema");
  v2.exec(migration_sql(2), "v2 schema");
  v2.exec(fmt::format("PRAGMA application_id = {}; PRAGMA user_version = 2;", kApplicationId), "v2 identity");
  v2.exec(
      "INSERT INTO runs (id, experiment_name, experiment_path, experiment_text, experiment_sha256, hilstand_version, "
      "stand_identity, started_at_utc, ended_at_utc, outcome, reason, settings_json, seed) VALUES "
      "(1, 'a', 'a.toml', '', '', '0.2.0', 'sim', '2026-01-01T00:00:00.000Z', '2026-01-01T00:13:30.000Z', "
      "'completed', 'profile done', '{\"prognoser\": {\"load_bound_fraction\": 0.3}, \"seed\": 7}', 7), "
      "(2, 'b', 'b.toml', '', '', '0.2.0', 'sim', '2026-01-02T00:00:00.000Z', '2026-01-02T00:13:30.000Z', "
      "'completed', 'cut-off', 'not json', NULL);"
      "INSERT INTO samples (run_id, time_s, pack1_voltage_v) VALUES (1, 0.0, 20.0), (1, 0.1, 19.9), (2, 0.0, 20);"
      "INSERT INTO estimates (run_id, time_s, pack, soc) VALUES (1, 0.0, 1, 1.0), (1, 0.1, 1, 0.99), (2, 0, 1, 0.5);"
      "INSERT INTO predictions (run_id, time_s, verdict) VALUES (1, 0.0, 'safe'), (2, 0.0, 'unsafe');"
      "INSERT INTO parasitic_estimates (run_id, time_s, R_p_median_ohm) VALUES (2, 0.0, 9.5);"
      "INSERT INTO events (run_id, time_s, kind, detail) VALUES (1, 0.05, 'relay_switch', 'closed'), "
      "(1, 0.1, 'detection', 'found'), (2, 0.0, 'cutoff', '17 V');",
      "v2 data");
}

TEST_F(AnalysisTest, AVersion2DatabaseIsMigratedWithItsRowsGivenToEachRunsLiveAnalysis) {
  make_v2_database(db_path);
  {
    ResultsStore store(db_path);
    EXPECT_TRUE(store.open_report().migrated);
    EXPECT_EQ(store.open_report().schema_version_found, 2);
    // The migrated database takes new runs and re-analyses as a new one does.
    const std::int64_t run = write_run(store);
    EXPECT_EQ(run, 3);
    store.write_analysis(reanalysis(1, "bound20"), rows_from(0.8, 0.3));
  }
  EXPECT_EQ(count(db_path, "PRAGMA user_version"), kSchemaVersion);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM analyses WHERE kind = 'live'"), 3);
  for (const char* table : {"estimates", "predictions", "parasitic_estimates"}) {
    SCOPED_TRACE(table);
    EXPECT_EQ(count(db_path, fmt::format("SELECT COUNT(*) FROM {} WHERE analysis_id IS NULL", table)), 0);
    EXPECT_EQ(count(db_path, fmt::format("SELECT COUNT(*) FROM {} t JOIN analyses a ON a.id = t.analysis_id "
                                         "WHERE a.run_id != t.run_id",
                                         table)),
              0);
  }
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM events WHERE kind = 'detection' AND analysis_id IS NULL"), 0);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM events WHERE kind != 'detection' AND analysis_id IS NOT NULL"), 0);

  ResultsReader reader(db_path);
  const auto a1 = reader.list_analyses(1);
  ASSERT_EQ(a1.size(), 2u);
  EXPECT_EQ(a1[0].kind, AnalysisKind::kLive);
  EXPECT_EQ(a1[0].created_at_utc, "2026-01-01T00:00:00.000Z");
  EXPECT_EQ(a1[0].hilstand_version, "0.2.0");
  EXPECT_THAT(a1[0].settings_json, HasSubstr("\"seed\":7"));
  EXPECT_EQ(a1[0].estimate_count, 2);
  EXPECT_DOUBLE_EQ(*a1[0].final_soc, 0.99);
  EXPECT_DOUBLE_EQ(*a1[0].first_detection_time_s, 0.1);
  const auto a2 = reader.list_analyses(2);
  ASSERT_EQ(a2.size(), 1u);
  EXPECT_EQ(a2[0].settings_json, "{}");  // settings that were not JSON: nothing to take from
  EXPECT_DOUBLE_EQ(*a2[0].rp_estimate_ohm, 9.5);

  const auto runs = reader.list_runs();
  ASSERT_EQ(runs.size(), 3u);
  EXPECT_DOUBLE_EQ(*runs[0].final_soc, 0.99);
  EXPECT_DOUBLE_EQ(*runs[0].first_detection_time_s, 0.1);
  EXPECT_DOUBLE_EQ(*runs[1].first_unsafe_time_s, 0.0);
  EXPECT_DOUBLE_EQ(*runs[1].cutoff_time_s, 0.0);
  EXPECT_DOUBLE_EQ(*runs[1].rp_estimate_ohm, 9.5);
}

}  // namespace
}  // namespace hilstand::store
