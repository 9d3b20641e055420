// Schema version 5: up to eight pack voltages per sample. A version-4 file
// with runs migrates with every row intact, and the queries written against
// pack1_voltage_v / pack2_voltage_v and the live_* views read as before.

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

std::string text_of(const std::string& path, const std::string& sql) {
  Database db(path, OpenMode::kReadOnly);
  const Value v = db.scalar(sql, "reading");
  return std::holds_alternative<std::string>(v) ? std::get<std::string>(v) : std::string("<not text>");
}

std::int64_t count(const std::string& path, const std::string& sql) {
  Database db(path, OpenMode::kReadOnly);
  return db.scalar_int(sql, "counting");
}

// A version-4 file as hilstand 0.4 left it: a completed two-pack run with its
// samples, an estimate and a prediction of its live analysis.
void make_v4_database(const std::string& path) {
  Database v4(path, OpenMode::kReadWriteCreate);
  for (int v = 1; v <= 4; ++v) v4.exec(migration_sql(v), fmt::format("v{} schema", v));
  v4.exec(fmt::format("PRAGMA application_id = {}; PRAGMA user_version = 4;", kApplicationId), "v4 identity");
  v4.exec(
      "INSERT INTO runs (id, experiment_name, experiment_path, experiment_text, experiment_sha256, "
      "hilstand_version, stand_identity, started_at_utc, ended_at_utc, outcome, reason, settings_json, seed) VALUES "
      "(3, 'nominal', 'nominal.toml', 'x = 1', 'abc', '0.4.0', 'sim', '2026-01-01T00:00:00.000Z', "
      "'2026-01-01T00:13:30.000Z', 'completed', 'profile done', '{}', 1);"
      "INSERT INTO samples (run_id, time_s, string_voltage_v, pack1_voltage_v, pack2_voltage_v, relay_closed) VALUES "
      "(3, 0.0, 40.0, 20.0, 20.0, 0), (3, 0.1, 39.8, 19.9, 19.9, 1), (3, 0.2, 39.6, 19.8, 19.8, 1);"
      "INSERT INTO estimates (run_id, time_s, pack, soc, analysis_id) VALUES (3, 0.2, 1, 0.9, 1), (3, 0.2, 2, 0.8, 1);"
      "INSERT INTO predictions (run_id, time_s, verdict, analysis_id) VALUES (3, 0.2, 'safe', 1);",
      "v4 data");
}

TEST(SchemaV5Test, AVersion4DatabaseWithSamplesMigratesIntactAndOldQueriesStillWork) {
  testing::TempDir dir;
  const std::string db_path = dir.file("results.db");
  make_v4_database(db_path);
  const std::string query = "SELECT group_concat(printf('%.1f:%.2f:%.2f:%.2f:%d', time_s, string_voltage_v, "
                            "pack1_voltage_v, pack2_voltage_v, relay_closed), '|') FROM samples WHERE run_id = 3";
  const std::string before = text_of(db_path, query);
  {
    ResultsStore store(db_path);
    EXPECT_TRUE(store.open_report().migrated);
    EXPECT_EQ(store.open_report().schema_version_found, 4);
  }
  EXPECT_EQ(count(db_path, "PRAGMA user_version"), kSchemaVersion);
  EXPECT_EQ(text_of(db_path, "PRAGMA integrity_check"), "ok");
  EXPECT_EQ(text_of(db_path, query), before);  // the query a lab engineer wrote for version 4
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM samples WHERE pack3_voltage_v IS NOT NULL "
                           "OR pack8_voltage_v IS NOT NULL"),
            0);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM live_estimates WHERE run_id = 3"), 2);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM live_predictions WHERE run_id = 3"), 1);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM sample_pack_voltages WHERE run_id = 3"), 6);

  ResultsReader reader(db_path);
  const auto runs = reader.list_runs();
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_EQ(runs[0].sample_count, 3);
  const auto samples = reader.samples(3);
  ASSERT_EQ(samples.size(), 3u);
  EXPECT_DOUBLE_EQ(samples[1].pack_voltage_v[0], 19.9);
  EXPECT_DOUBLE_EQ(samples[1].pack_voltage_v[1], 19.9);
  EXPECT_TRUE(std::isnan(samples[1].pack_voltage_v[2]));
  // A two-pack run exports the columns it always did.
  EXPECT_THAT(reader.export_table(3, ExportTable::kSamples).columns,
              ::testing::ElementsAre("time_s", "set_current_a", "cycler_current_a", "battery_current_a",
                                     "string_voltage_v", "pack1_voltage_v", "pack2_voltage_v", "relay_closed",
                                     "parasitic_resistance_ohm"));
}

TEST(SchemaV5Test, EveryPackOfAnEightPackStringIsStoredAndReadBack) {
  testing::TempDir dir;
  const std::string db_path = dir.file("results.db");
  std::int64_t run = 0;
  {
    ResultsStore store(db_path);
    RunHeader h;
    h.experiment_name = "eight";
    h.experiment_path = "eight.toml";
    h.experiment_text = "text";
    h.hilstand_version = "0.5.0";
    h.stand_identity = "sim";
    h.started_at = kStart;
    run = store.begin_run(h);
    for (int k = 0; k < 3; ++k) {
      SampleRow s;
      s.time_s = 0.1 * k;
      for (std::size_t p = 0; p < kMaxPacksPerString; ++p) s.pack_voltage_v[p] = 20.0 + 0.01 * static_cast<double>(p) - 0.1 * k;
      store.add_sample(run, s);
    }
    store.end_run(run, RunOutcome::kCompleted, "profile done", kStart);
  }
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM samples WHERE pack8_voltage_v IS NOT NULL"), 3);
  EXPECT_EQ(text_of(db_path, "SELECT printf('%.2f', pack8_voltage_v) FROM samples WHERE time_s = 0"), "20.07");
  EXPECT_EQ(count(db_path, "SELECT COUNT(DISTINCT pack) FROM sample_pack_voltages"), 8);

  ResultsReader reader(db_path);
  const auto samples = reader.samples(run);
  ASSERT_EQ(samples.size(), 3u);
  for (std::size_t p = 0; p < kMaxPacksPerString; ++p) {
    EXPECT_DOUBLE_EQ(samples[2].pack_voltage_v[p], 20.0 + 0.01 * static_cast<double>(p) - 0.2) << "pack " << p + 1;
  }
  const auto exported = reader.export_table(run, ExportTable::kSamples);
  EXPECT_THAT(exported.columns, ::testing::Contains("pack8_voltage_v"));
  EXPECT_THAT(exported.columns, ::testing::Not(::testing::Contains("pack9_voltage_v")));
  EXPECT_EQ(exported.columns.size(), 5u + kMaxPacksPerString + 2u);
}

}  // namespace
}  // namespace hilstand::store
