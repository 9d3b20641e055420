// Schema version 7: the files a run read, stored once by content; a UUID per
// run and campaign; the host, cycler serial and channel of a run. A version-6
// file with runs migrates intact and every run and campaign gets a UUID.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <set>

#include "store/results_reader.h"
#include "store/results_store.h"
#include "store/schema.h"
#include "store/sha256.h"
#include "store/uuid.h"
#include "support/temp_dir.h"

namespace hilstand::store {
namespace {

std::string text_of(const std::string& path, const std::string& sql) {
  Database db(path, OpenMode::kReadOnly);
  const Value v = db.scalar(sql, "reading");
  return std::holds_alternative<std::string>(v) ? std::get<std::string>(v) : std::string("<not text>");
}

std::int64_t count(const std::string& path, const std::string& sql) {
  Database db(path, OpenMode::kReadOnly);
  return db.scalar_int(sql, "counting");
}

// A version-6 file as hilstand 0.6 left it: a campaign of two completed runs with samples and steps.
void make_v6_database(const std::string& path) {
  Database v6(path, OpenMode::kReadWriteCreate);
  for (int v = 1; v <= 6; ++v) v6.exec(migration_sql(v), fmt::format("v{} schema", v));
  v6.exec(fmt::format("PRAGMA application_id = {}; PRAGMA user_version = 6;", kApplicationId), "v6 identity");
  v6.exec(
      "INSERT INTO campaigns (id, name, created_at_utc) VALUES (2, 'sweep', '2026-01-01T00:00:00.000Z');"
      "INSERT INTO runs (id, campaign_id, campaign_position, experiment_name, experiment_path, experiment_text, "
      "experiment_sha256, hilstand_version, stand_identity, started_at_utc, ended_at_utc, outcome, reason, "
      "settings_json, seed) VALUES "
      "(3, 2, 0, 'a', 'a.toml', 'x = 1', 'abc', '0.6.0', 'sim', '2026-01-01T00:00:00.000Z', "
      "'2026-01-01T00:13:30.000Z', 'completed', 'profile done', '{}', 1),"
      "(4, 2, 1, 'b', 'b.toml', 'x = 2', 'def', '0.6.0', 'sim', '2026-01-01T00:20:00.000Z', "
      "'2026-01-01T00:33:30.000Z', 'completed', 'profile done', '{}', 2);"
      "INSERT INTO samples (run_id, time_s, string_voltage_v, pack1_voltage_v, pack2_voltage_v, relay_closed) VALUES "
      "(3, 0.0, 40.0, 20.0, 20.0, 0), (3, 0.1, 39.8, 19.9, 19.9, 1), (4, 0.0, 40.0, 20.0, 20.0, 0);"
      "INSERT INTO steps (run_id, step_index, name, kind, started_s, ended_s, end_reason, charge_c) VALUES "
      "(4, 1, 'relax', 'rest', 0, 0.1, 'duration 0.1 s', 0);",
      "v6 data");
}

TEST(SchemaV7Test, AVersion6DatabaseWithRunsMigratesIntactAndEveryRunAndCampaignGetsAUuid) {
  testing::TempDir dir;
  const std::string db_path = dir.file("results.db");
  make_v6_database(db_path);
  const std::string runs_query =
      "SELECT group_concat(id || ':' || campaign_id || ':' || experiment_name || ':' || experiment_sha256 || ':' || "
      "outcome || ':' || seed, '|') FROM runs";
  const std::string samples_query = "SELECT group_concat(run_id || ':' || time_s || ':' || pack1_voltage_v, '|') "
                                    "FROM samples";
  const std::string runs_before = text_of(db_path, runs_query);
  const std::string samples_before = text_of(db_path, samples_query);
  {
    ResultsStore store(db_path);
    EXPECT_TRUE(store.open_report().migrated);
    EXPECT_EQ(store.open_report().schema_version_found, 6);
  }
  EXPECT_EQ(count(db_path, "PRAGMA user_version"), kSchemaVersion);
  EXPECT_EQ(text_of(db_path, "PRAGMA integrity_check"), "ok");
  EXPECT_EQ(text_of(db_path, runs_query), runs_before);
  EXPECT_EQ(text_of(db_path, samples_query), samples_before);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM steps WHERE run_id = 4"), 1);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM run_inputs"), 0);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM runs WHERE stand_host = '' AND cycler_serial = '' "
                           "AND channel IS NULL"),
            2);

  ResultsReader reader(db_path);
  const RunsRow a = reader.run(3);
  const RunsRow b = reader.run(4);
  EXPECT_TRUE(is_canonical_uuid(a.uuid)) << a.uuid;
  EXPECT_TRUE(is_canonical_uuid(b.uuid)) << b.uuid;
  EXPECT_NE(a.uuid, b.uuid);
  EXPECT_EQ(a.uuid[14], '4');  // version 4
  EXPECT_NE(std::string("89ab").find(a.uuid[19]), std::string::npos);  // variant 10
  EXPECT_TRUE(is_canonical_uuid(text_of(db_path, "SELECT uuid FROM campaigns WHERE id = 2")));
  EXPECT_TRUE(reader.run_inputs(3).empty());
}

TEST(SchemaV7Test, NewUuidsAreCanonicalVersion4AndDistinct) {
  std::set<std::string> seen;
  for (int k = 0; k < 1000; ++k) {
    const std::string u = new_uuid_v4();
    ASSERT_TRUE(is_canonical_uuid(u)) << u;
    ASSERT_EQ(u[14], '4') << u;
    ASSERT_NE(std::string("89ab").find(u[19]), std::string::npos) << u;
    seen.insert(u);
  }
  EXPECT_EQ(seen.size(), 1000u);
  EXPECT_FALSE(is_canonical_uuid("6F9619FF-8B86-D011-B42D-00C04FC964FF"));  // upper case
  EXPECT_FALSE(is_canonical_uuid("6f9619ff8b86d011b42d00c04fc964ff"));
}

TEST(SchemaV7Test, ARunsInputsAreStoredOnceByContentAndReadBackByRoleAndPath) {
  testing::TempDir dir;
  const std::string db_path = dir.file("results.db");
  const std::string battery = "[battery]\nq_max = 1 C\n";
  std::int64_t first = 0, second = 0;
  {
    ResultsStore store(db_path);
    RunHeader h;
    h.experiment_name = "nominal";
    h.experiment_path = "experiments/nominal.toml";
    h.experiment_text = "x = 1";
    h.hilstand_version = "test";
    h.stand_identity = "sim";
    h.stand_host = "bench-3";
    h.cycler_serial = "MC-1234";
    h.channel = 2;
    h.uuid = "0d5b8ef2-6f4e-4d0a-9a55-3c1f2b7e9a01";
    h.inputs = {{InputRole::kExperiment, "experiments/nominal.toml", "x = 1"},
                {InputRole::kBattery, "../profiles/b1.toml", battery},
                {InputRole::kBattery, "../profiles/b2.toml", battery},
                {InputRole::kProfile, "p.csv", ""}};
    first = store.begin_run(h);
    store.end_run(first, RunOutcome::kCompleted, "done", std::chrono::system_clock::now());
    h.uuid.clear();
    h.channel.reset();
    second = store.begin_run(h);
    store.end_run(second, RunOutcome::kCompleted, "done", std::chrono::system_clock::now());
  }
  // Three distinct contents: the experiment, the battery file both packs share, the empty profile.
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM input_files"), 3);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM run_inputs"), 8);
  EXPECT_EQ(count(db_path, fmt::format("SELECT size_bytes FROM input_files WHERE sha256 = '{}'", sha256_hex(battery))),
            static_cast<std::int64_t>(battery.size()));
  ResultsReader reader(db_path);
  const RunsRow r = reader.run(first);
  EXPECT_EQ(r.uuid, "0d5b8ef2-6f4e-4d0a-9a55-3c1f2b7e9a01");
  EXPECT_EQ(r.stand_host, "bench-3");
  EXPECT_EQ(r.cycler_serial, "MC-1234");
  EXPECT_EQ(r.channel, std::optional<std::int64_t>(2));
  EXPECT_TRUE(is_canonical_uuid(reader.run(second).uuid));
  EXPECT_FALSE(reader.run(second).channel.has_value());
  const std::vector<StoredInput> inputs = reader.run_inputs(first);
  ASSERT_EQ(inputs.size(), 4u);
  EXPECT_EQ(inputs[0].file.role, InputRole::kBattery);  // by role text, then path
  EXPECT_EQ(inputs[0].file.path, "../profiles/b1.toml");
  EXPECT_EQ(inputs[0].file.content, battery);
  EXPECT_EQ(inputs[0].sha256, sha256_hex(battery));
  EXPECT_EQ(inputs[2].file.role, InputRole::kExperiment);
  EXPECT_EQ(inputs[3].file.role, InputRole::kProfile);
  EXPECT_EQ(inputs[3].file.content, "");
}

}  // namespace
}  // namespace hilstand::store
