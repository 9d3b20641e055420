// The PostgreSQL schema is SQLite's (src/store/SCHEMA.md, "PostgreSQL"): every
// table and view of a new SQLite file exists on the server with the same
// columns in the same order, and the server's only additions are the ones
// pg_schema.cc lists. A migration added to one engine and not the other
// fails here.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <map>
#include <set>

#include "pg/pg_schema.h"
#include "store/results_store.h"
#include "store/sqlite.h"
#include "support/pg_server.h"

namespace hilstand::pg {
namespace {

namespace fs = std::filesystem;

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

TEST(SchemaParity, EveryTableAndViewHasTheSameColumnsOnBothEngines) {
  const fs::path dir = fs::temp_directory_path() / fmt::format("hilstand-parity-{}", ::getpid());
  fs::create_directories(dir);
  const std::string file = (dir / "results.db").string();
  { store::ResultsStore s(file); }

  std::map<std::string, std::vector<std::string>> sqlite;  // table or view -> columns in order
  {
    store::Database db(file, store::OpenMode::kReadOnly);
    store::Statement objects(db, "SELECT name FROM sqlite_schema WHERE type IN ('table', 'view') "
                                 "AND name NOT LIKE 'sqlite_%' ORDER BY name", "listing");
    std::vector<std::string> names;
    while (objects.step()) names.push_back(objects.column_text(0));
    for (const auto& n : names) {
      store::Statement cols(db, "SELECT name FROM pragma_table_info(?) ORDER BY cid", "columns");
      cols.bind(1, n);
      while (cols.step()) sqlite[n].push_back(lower(cols.column_text(0)));
    }
  }

  ASSERT_GE(sqlite.size(), 17u);  // 10 tables and 9 views at version 7, and the journal's
  ASSERT_EQ(sqlite["samples"].size(), 16u);
  testing::TestPostgres server;
  server.create_database("parity");
  Connection c(server.url("parity"));
  check_and_migrate(c, true);
  std::map<std::string, std::vector<std::string>> pg;
  Result r = c.exec("SELECT table_name, column_name FROM information_schema.columns WHERE table_schema = 'public' "
                    "ORDER BY table_name, ordinal_position",
                    "columns");
  for (int i = 0; i < r.rows(); ++i) pg[r.text(i, 0)].push_back(r.text(i, 1));

  // Only in the stand's journal: how far each run was forwarded. Only on the
  // server: the schema's identity (SQLite keeps it in PRAGMAs).
  const std::set<std::string> journal_only = {"forwarding"}, server_only = {"hilstand_schema"};
  for (const auto& [name, columns] : sqlite) {
    if (journal_only.count(name)) continue;
    ASSERT_TRUE(pg.count(name)) << name << " is missing on PostgreSQL";
    std::vector<std::string> server_columns = pg[name];
    // The data tables' explicit rowid and forwarded rowid (pg_schema.cc), last.
    if (server_columns.size() >= 2 && server_columns[server_columns.size() - 2] == "rowid" &&
        server_columns.back() == "source_rowid") {
      server_columns.resize(server_columns.size() - 2);
    } else if (name.starts_with("live_") && server_columns.size() >= 2) {
      server_columns.resize(server_columns.size() - 2);  // SELECT e.* of a data table
    }
    EXPECT_EQ(server_columns, columns) << name;
  }
  for (const auto& [name, columns] : pg) {
    if (server_only.count(name)) continue;
    EXPECT_TRUE(sqlite.count(name)) << name << " is only on PostgreSQL";
  }
  std::error_code ec;
  fs::remove_all(dir, ec);
}

// A lab store of version 7 (the first on PostgreSQL) is migrated by a writer,
// its runs' filter columns filled from their records; a reader is told which
// command migrates it.
TEST(SchemaParity, AVersionSevenLabStoreIsMigratedWithTheFilterColumnsFilledFromTheRecords) {
  testing::TestPostgres server;
  server.create_database("fresh");
  server.create_database("v7");
  Connection fresh(server.url("fresh"));
  check_and_migrate(fresh, true);
  Connection c(server.url("v7"));
  check_and_migrate(c, true);
  // Version 7 as it was: the runs table without the two columns.
  c.exec("ALTER TABLE runs DROP COLUMN profile_end_s; ALTER TABLE runs DROP COLUMN prediction_interval_s; "
         "ALTER TABLE runs DROP COLUMN end_kind; "
         "UPDATE hilstand_schema SET version = 7",
         "making a version 7 store");
  for (const char* record : {R"({"profile_end_s": 810.0, "prognoser": {"prediction_interval_s": 30.0}})", "{}",
                             "not json"}) {
    c.exec_params("INSERT INTO runs (experiment_name, experiment_path, experiment_text, experiment_sha256, "
                  "hilstand_version, stand_identity, started_at_utc, settings_json, uuid) "
                  "VALUES ('e', 'e.toml', '', '', 'v7', 'stand', '2026-01-01T00:00:00Z', $1, gen_random_uuid())",
                  {param(std::string_view(record))}, "a version 7 run");
  }
  try {
    check_and_migrate(c, false);
    FAIL() << "a reader opened a version 7 store without migrating it";
  } catch (const PgError& e) {
    EXPECT_THAT(e.what(), ::testing::HasSubstr("schema version 7"));
    EXPECT_THAT(e.what(), ::testing::HasSubstr("`hilstand sync`"));
  }
  const PgSchemaCheck check = check_and_migrate(c, true);
  EXPECT_EQ(check.found_version, 7);
  EXPECT_TRUE(check.migrated);
  Result r = c.exec("SELECT profile_end_s, prediction_interval_s FROM runs ORDER BY id", "reading");
  ASSERT_EQ(r.rows(), 3);
  EXPECT_EQ(r.text(0, 0), "810");
  EXPECT_EQ(r.text(0, 1), "30");
  for (int row = 1; row < 3; ++row) {
    EXPECT_TRUE(r.is_null(row, 0)) << row;
    EXPECT_TRUE(r.is_null(row, 1)) << row;
  }
  auto columns = [](Connection& db) {
    Result cols = db.exec("SELECT column_name, data_type FROM information_schema.columns WHERE table_schema = "
                          "'public' AND table_name = 'runs' ORDER BY ordinal_position",
                          "columns");
    std::vector<std::string> out;
    for (int i = 0; i < cols.rows(); ++i) out.push_back(cols.text(i, 0) + " " + cols.text(i, 1));
    return out;
  };
  EXPECT_EQ(columns(c), columns(fresh));
  EXPECT_EQ(c.exec("SELECT version FROM hilstand_schema", "version").int64(0, 0), kPgSchemaVersion);
}

}  // namespace
}  // namespace hilstand::pg
