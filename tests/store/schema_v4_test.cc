// Schema version 4: the outcome unsafe_stop (runs rebuilt for its CHECK
// constraint) and the episodes of a parasitic load; a version-3 file with runs
// migrates with every row intact.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fmt/format.h>

#include "store/results_reader.h"
#include "store/results_store.h"
#include "store/schema.h"
#include "support/temp_dir.h"

namespace hilstand::store {
namespace {

const std::chrono::system_clock::time_point kStart{std::chrono::seconds(1'800'000'000)};

std::int64_t count(const std::string& path, const std::string& sql) {
  Database db(path, OpenMode::kReadOnly);
  return db.scalar_int(sql, "counting");
}

std::string text_of(const std::string& path, const std::string& sql) {
  Database db(path, OpenMode::kReadOnly);
  const Value v = db.scalar(sql, "reading");
  return std::holds_alternative<std::string>(v) ? std::get<std::string>(v) : std::string("<not text>");
}

RunHeader header(const std::string& name) {
  RunHeader h;
  h.experiment_name = name;
  h.experiment_path = name + ".toml";
  h.experiment_text = "text";
  h.hilstand_version = "0.4.0";
  h.stand_identity = "sim";
  h.started_at = kStart;
  return h;
}

class SchemaV4Test : public ::testing::Test {
 protected:
  testing::TempDir dir;
  std::string db_path = dir.file("results.db");
};

// A version-3 file as hilstand 0.3 left it: two runs (one in a campaign, one
// still open), their rows and a re-analysis.
void make_v3_database(const std::string& path) {
  Database v3(path, OpenMode::kReadWriteCreate);
  for (int v = 1; v <= 3; ++v) v3.exec(migration_sql(v), fmt::format("v{} schema", v));
  v3.exec(fmt::format("PRAGMA application_id = {}; PRAGMA user_version = 3;", kApplicationId), "v3 identity");
  v3.exec(
      "INSERT INTO campaigns (id, name, created_at_utc) VALUES (1, 'paper', '2026-01-01T00:00:00.000Z');"
      "INSERT INTO runs (id, campaign_id, campaign_position, experiment_name, experiment_path, experiment_text, "
      "experiment_sha256, hilstand_version, stand_identity, started_at_utc, ended_at_utc, outcome, reason, "
      "settings_json, seed) VALUES "
      "(4, 1, 0, 'rp5', 'rp5.toml', 'x = 1', 'abc', '0.3.0', 'sim', '2026-01-01T00:00:00.000Z', "
      "'2026-01-01T00:13:30.000Z', 'completed', 'profile done', '{\"seed\": 7}', 7), "
      "(9, NULL, NULL, 'open', 'open.toml', '', '', '0.3.0', 'sim', '2026-01-02T00:00:00.000Z', NULL, "
      "'running', '', '{}', NULL);"
      "INSERT INTO samples (run_id, time_s, pack1_voltage_v) VALUES (4, 0.0, 20.0), (4, 0.1, 19.9), (9, 0, 20);"
      "INSERT INTO analyses (run_id, name, kind, created_at_utc, hilstand_version) "
      "VALUES (4, 'bound20', 'reprocess', '2026-01-03T00:00:00.000Z', '0.3.0');"
      "INSERT INTO estimates (run_id, time_s, pack, soc, analysis_id) VALUES (4, 0.1, 1, 0.9, 1), (4, 0.1, 1, 0.8, 3);"
      "INSERT INTO parasitic_estimates (run_id, time_s, R_p_median_ohm, analysis_id) VALUES (4, 0.1, 5.5, 1);"
      "INSERT INTO events (run_id, time_s, kind, detail) VALUES (4, 0.05, 'relay_switch', 'closed 5 ohm');",
      "v3 data");
}

TEST_F(SchemaV4Test, AVersion3DatabaseWithRunsMigratesIntactAndAcceptsUnsafeStop) {
  make_v3_database(db_path);
  const std::string runs_before = text_of(db_path, "SELECT group_concat(line, '|') FROM (SELECT "
                                                   "printf('%d,%s,%s,%s,%s,%s,%s,%s', id, campaign_id, "
                                                   "campaign_position, experiment_name, ended_at_utc, outcome, "
                                                   "settings_json, seed) AS line FROM runs ORDER BY id)");
  {
    ResultsStore store(db_path);
    EXPECT_TRUE(store.open_report().migrated);
    EXPECT_EQ(store.open_report().schema_version_found, 3);
    EXPECT_EQ(store.open_report().interrupted_runs, std::vector<std::int64_t>{9});
    // The rebuilt runs table keeps its trigger: a new run gets its live analysis.
    const std::int64_t run = store.begin_run(header("after"));
    EXPECT_EQ(run, 10);
    ASSERT_TRUE(store.live_analysis_id(run));
    store.end_run(run, RunOutcome::kUnsafeStop, "the relays did not open", kStart);
  }
  EXPECT_EQ(count(db_path, "PRAGMA user_version"), kSchemaVersion);
  EXPECT_EQ(text_of(db_path, "PRAGMA integrity_check"), "ok");
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM pragma_foreign_key_check"), 0);
  // Every row of the old runs is there, with its id, the open one marked interrupted.
  const std::string runs_after = text_of(db_path, "SELECT group_concat(line, '|') FROM (SELECT "
                                                  "printf('%d,%s,%s,%s,%s,%s,%s,%s', id, campaign_id, "
                                                  "campaign_position, experiment_name, ended_at_utc, "
                                                  "replace(outcome, 'interrupted', 'running'), settings_json, seed) "
                                                  "AS line FROM runs WHERE id < 10 ORDER BY id)");
  EXPECT_EQ(runs_after, runs_before);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM samples"), 3);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM analyses"), 4);  // 2 live, 1 re-analysis, the new run's live
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM estimates"), 2);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM parasitic_estimates WHERE episode IS NULL"), 1);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM sqlite_schema WHERE type = 'index' AND tbl_name = 'runs' "
                           "AND name IN ('runs_by_campaign', 'runs_open')"),
            2);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM sqlite_schema WHERE name = 'runs_v4'"), 0);
  EXPECT_EQ(text_of(db_path, "SELECT outcome FROM runs WHERE id = 10"), "unsafe_stop");
  EXPECT_EQ(count(db_path, "SELECT not_completed FROM campaign_summary WHERE id = 1"), 0);

  ResultsReader reader(db_path);
  const auto runs = reader.list_runs();
  ASSERT_EQ(runs.size(), 3u);
  EXPECT_EQ(runs[0].id, 4);
  EXPECT_EQ(runs[0].sample_count, 2);
  EXPECT_DOUBLE_EQ(*runs[0].final_soc, 0.9);       // the live analysis's, not the re-analysis's
  EXPECT_DOUBLE_EQ(*runs[0].rp_estimate_ohm, 5.5);  // no episode recorded: the last median
  EXPECT_TRUE(runs[0].rp_episodes.empty());
  EXPECT_EQ(runs[1].outcome, RunOutcome::kInterrupted);
  EXPECT_EQ(runs[2].outcome, RunOutcome::kUnsafeStop);
}

TEST_F(SchemaV4Test, AnOutcomeOutsideTheListIsStillRefused) {
  { ResultsStore store(db_path); }
  Database db(db_path, OpenMode::kReadWrite);
  EXPECT_THROW(db.exec("INSERT INTO runs (experiment_name, experiment_path, experiment_text, experiment_sha256, "
                       "hilstand_version, stand_identity, started_at_utc, outcome) "
                       "VALUES ('a', 'a', '', '', '', '', '', 'exploded')",
                       "writing a bad outcome"),
               StoreError);
  EXPECT_EQ(parse_outcome("unsafe_stop"), RunOutcome::kUnsafeStop);
  EXPECT_EQ(to_string(RunOutcome::kUnsafeStop), "unsafe_stop");
}

TEST_F(SchemaV4Test, EpisodesOfALoadThatComesAndGoesAreSummarisedPerEpisode) {
  std::int64_t run = 0;
  {
    ResultsStore store(db_path);
    run = store.begin_run(header("rp5-rp10"));
    auto add = [&](double t, double median, int episode) {
      ParasiticRow r;
      r.time_s = t;
      r.R_p_ohm = median;
      r.R_p_median_ohm = median;
      r.episode = episode;
      store.add_parasitic(run, r);
    };
    add(200.7, 4.0, 1);
    add(300.0, 4.9, 1);
    add(400.3, 5.0, 1);
    add(550.7, 9.0, 2);
    add(650.4, 10.0, 2);
    store.end_run(run, RunOutcome::kCompleted, "profile done", kStart);
  }
  EXPECT_EQ(text_of(db_path, "SELECT rp_episodes FROM run_summary"), "5.00 ohm 200.7-400.3 s; 10.0 ohm 550.7-650.4 s");
  EXPECT_EQ(count(db_path, "SELECT rp_episode_count FROM run_summary"), 2);
  EXPECT_EQ(count(db_path, "SELECT rp_episode_count FROM analysis_summary WHERE kind = 'live'"), 2);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM live_parasitic_estimates WHERE episode = 2"), 2);

  ResultsReader reader(db_path);
  const auto runs = reader.list_runs();
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_DOUBLE_EQ(*runs[0].rp_estimate_ohm, 10.0);
  ASSERT_EQ(runs[0].rp_episodes.size(), 2u);
  EXPECT_EQ(runs[0].rp_episodes[0].episode, 1);
  EXPECT_DOUBLE_EQ(runs[0].rp_episodes[0].first_time_s, 200.7);
  EXPECT_DOUBLE_EQ(runs[0].rp_episodes[0].last_time_s, 400.3);
  EXPECT_DOUBLE_EQ(*runs[0].rp_episodes[0].R_p_ohm, 5.0);
  EXPECT_DOUBLE_EQ(*runs[0].rp_episodes[1].R_p_ohm, 10.0);
  const auto shown = reader.show_run(run);
  ASSERT_TRUE(shown);
  EXPECT_EQ(shown->summary.rp_episodes.size(), 2u);
}

}  // namespace
}  // namespace hilstand::store
