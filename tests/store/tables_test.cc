// The table descriptions (store/tables.h) are what the migrations make: a new
// file and a file migrated from version 1 hold exactly the described tables,
// each with the described columns in order (type, NOT NULL, default, primary
// key, reference) and the described CHECK clauses. A migration that adds a
// column the descriptions lack, or a description no migration made, fails here.

#include <gtest/gtest.h>

#include <fmt/format.h>

#include <map>
#include <set>

#include "records/records.h"
#include "store/results_store.h"
#include "store/row_fields.h"
#include "store/schema.h"
#include "store/sqlite.h"
#include "store/tables.h"
#include "support/temp_dir.h"

namespace hilstand::store {
namespace {

std::string type_name(ColumnType t) {
  switch (t) {
    case ColumnType::kInteger: return "INTEGER";
    case ColumnType::kReal: return "REAL";
    case ColumnType::kText: return "TEXT";
    case ColumnType::kBlob: return "BLOB";
  }
  return "?";
}

// SQL with its runs of white space as one space, to find a clause in it.
std::string squeezed(const std::string& sql) {
  std::string out;
  for (const char c : sql) {
    const bool space = c == ' ' || c == '\n' || c == '\t';
    if (space && (out.empty() || out.back() == ' ')) continue;
    out += space ? ' ' : c;
  }
  return out;
}

// Every difference between the file's tables and the descriptions, one line each.
std::vector<std::string> differences(const std::string& file) {
  std::vector<std::string> found;
  Database db(file, OpenMode::kReadOnly);
  std::set<std::string> in_file;
  Statement objects(db, "SELECT name FROM sqlite_schema WHERE type = 'table' AND name NOT LIKE 'sqlite_%'", "tables");
  while (objects.step()) in_file.insert(objects.column_text(0));
  for (const Table& t : tables()) {
    if (!in_file.erase(std::string(t.name))) {
      found.push_back(fmt::format("{} is described but not in the file", t.name));
      continue;
    }
    Statement info(db, "SELECT name, type, \"notnull\", dflt_value, pk FROM pragma_table_info(?) ORDER BY cid", "info");
    info.bind(1, std::string(t.name));
    std::size_t i = 0;
    int key_columns = 0;
    for (; info.step(); ++i) {
      if (info.column_int(4) > 0) ++key_columns;
      if (i >= t.columns.size()) {
        found.push_back(fmt::format("{}.{} is in the file, not described", t.name, info.column_text(0)));
        continue;
      }
      const Column& c = t.columns[i];
      const std::string where = fmt::format("{}.{} (column {})", t.name, c.name, i);
      if (info.column_text(0) != c.name) found.push_back(fmt::format("{} is {} in the file", where, info.column_text(0)));
      if (info.column_text(1) != type_name(c.type)) found.push_back(fmt::format("{}: type {}", where, info.column_text(1)));
      // A primary key is NOT NULL by its nature; SQLite reports notnull only where written.
      if ((info.column_int(2) != 0) != c.not_null) found.push_back(fmt::format("{}: notnull {}", where, info.column_int(2)));
      const std::string dflt = info.is_null(3) ? "" : info.column_text(3);
      if (dflt != c.default_sql) found.push_back(fmt::format("{}: default '{}'", where, dflt));
      if ((info.column_int(4) == 1 && !t.constraints.starts_with("PRIMARY KEY")) != c.primary_key) {
        found.push_back(fmt::format("{}: pk {}", where, info.column_int(4)));
      }
    }
    if (i < t.columns.size()) found.push_back(fmt::format("{}.{} is described, not in the file", t.name, t.columns[i].name));
    if (t.constraints.starts_with("PRIMARY KEY") && key_columns < 2) {
      found.push_back(fmt::format("{}: the file has no key of several columns", t.name));
    }

    std::map<std::string, std::string> references;  // column -> "table(column)"
    Statement fk(db, "SELECT \"from\", \"table\", \"to\" FROM pragma_foreign_key_list(?)", "foreign keys");
    fk.bind(1, std::string(t.name));
    while (fk.step()) references[fk.column_text(0)] = fmt::format("{}({})", fk.column_text(1), fk.column_text(2));
    Statement sql(db, "SELECT sql FROM sqlite_schema WHERE name = ?", "sql");
    sql.bind(1, std::string(t.name));
    sql.step();
    const std::string create = squeezed(sql.column_text(0));
    for (const Column& c : t.columns) {
      const auto it = references.find(std::string(c.name));
      const std::string in_file_ref = it == references.end() ? "" : it->second;
      if (in_file_ref != c.references) found.push_back(fmt::format("{}.{}: references '{}'", t.name, c.name, in_file_ref));
      const std::string check = check_clause(c);
      if (!check.empty() && create.find(check) == std::string::npos) {
        found.push_back(fmt::format("{}.{}: the file lacks {}", t.name, c.name, check));
      }
    }
    if (!t.constraints.empty() && create.find(t.constraints) == std::string::npos) {
      found.push_back(fmt::format("{}: the file lacks {}", t.name, t.constraints));
    }
  }
  for (const std::string& extra : in_file) found.push_back(fmt::format("{} is in the file, not described", extra));
  return found;
}

TEST(Tables, ANewFileHoldsExactlyTheDescribedTables) {
  testing::TempDir dir;
  const std::string file = dir.file("results.db");
  { ResultsStore store(file); }
  const std::vector<std::string> found = differences(file);
  EXPECT_TRUE(found.empty()) << fmt::format("{}", fmt::join(found, "\n"));
}

TEST(Tables, AFileMigratedFromVersionOneHoldsExactlyTheDescribedTables) {
  testing::TempDir dir;
  const std::string file = dir.file("results.db");
  {
    Database db(file, OpenMode::kReadWriteCreate);
    db.exec(migration_sql(1), "version 1");
    db.exec(fmt::format("PRAGMA application_id = {}; PRAGMA user_version = 1;", kApplicationId), "identity");
  }
  { ResultsStore store(file); }
  const std::vector<std::string> found = differences(file);
  EXPECT_TRUE(found.empty()) << fmt::format("{}", fmt::join(found, "\n"));
}

// The views are written once (store/views.cc) and made anew by every
// migration: a file migrated from any older version, even one holding a view
// of an old shape, has exactly a new file's views.
std::map<std::string, std::string> views_of(const std::string& file) {
  Database db(file, OpenMode::kReadOnly);
  Statement s(db, "SELECT name, sql FROM sqlite_schema WHERE type = 'view'", "views");
  std::map<std::string, std::string> views;
  while (s.step()) views[s.column_text(0)] = s.column_text(1);
  return views;
}

TEST(Tables, AFileMigratedFromAnyVersionHasTheViewsOfANewFile) {
  testing::TempDir dir;
  const std::string fresh = dir.file("fresh.db");
  { ResultsStore store(fresh); }
  const std::map<std::string, std::string> expected = views_of(fresh);
  ASSERT_EQ(expected.size(), 9u);
  for (int from = 1; from < kSchemaVersion; ++from) {
    const std::string file = dir.file(fmt::format("v{}.db", from));
    {
      Database db(file, OpenMode::kReadWriteCreate);
      for (int v = 1; v <= from; ++v) db.exec(migration_sql(v), fmt::format("version {}", v));
      db.exec("CREATE VIEW run_summary AS SELECT id, experiment_name AS name FROM runs", "an old view");
      db.exec(fmt::format("PRAGMA application_id = {}; PRAGMA user_version = {};", kApplicationId, from), "identity");
    }
    { ResultsStore store(file); }
    EXPECT_EQ(views_of(file), expected) << "migrated from version " << from;
  }
}

// Version 8 made what queries filter runs on columns: a file of version 7
// gets them filled from each run's record, and a run whose record holds none
// (or is not JSON) gets NULL.
TEST(Tables, MigratingToVersionEightFillsTheFilterColumnsFromTheRunsRecords) {
  testing::TempDir dir;
  const std::string file = dir.file("results.db");
  {
    Database db(file, OpenMode::kReadWriteCreate);
    for (int v = 1; v <= 7; ++v) db.exec(migration_sql(v), fmt::format("version {}", v));
    db.exec(fmt::format("PRAGMA application_id = {}; PRAGMA user_version = 7;", kApplicationId), "identity");
    for (const char* record : {R"({"profile_end_s": 810.0, "prognoser": {"prediction_interval_s": 30.0}})", "{}",
                               "not json"}) {
      Statement insert(db,
                       "INSERT INTO runs (experiment_name, experiment_path, experiment_text, experiment_sha256, "
                       "hilstand_version, stand_identity, started_at_utc, settings_json) "
                       "VALUES ('e', 'e.toml', '', '', 'v7', 'stand', '2026-01-01T00:00:00Z', ?)",
                       "a version 7 run");
      insert.bind(1, std::string(record));
      insert.step();
    }
  }
  { ResultsStore store(file); }
  Database db(file, OpenMode::kReadOnly);
  Statement s(db, "SELECT profile_end_s, prediction_interval_s FROM runs ORDER BY id", "reading");
  ASSERT_TRUE(s.step());
  EXPECT_EQ(s.column_double(0), 810.0);
  EXPECT_EQ(s.column_double(1), 30.0);
  for (int run = 2; run <= 3; ++run) {
    ASSERT_TRUE(s.step());
    EXPECT_TRUE(s.is_null(0)) << "run " << run;
    EXPECT_TRUE(s.is_null(1)) << "run " << run;
  }
  EXPECT_TRUE(differences(file).empty()) << fmt::format("{}", fmt::join(differences(file), "\n"));
}

// The row writers insert every described column from its row's field
// (store/row_fields.cc); a column without one stops the writer at once.
TEST(Tables, EveryDescribedColumnOfARowTableHasItsRowsField) {
  EXPECT_EQ(column_list(in_table_order("samples", sample_fields<Statement>())).substr(0, 22), "run_id, time_s, set_cu");
  EXPECT_EQ(in_table_order("estimates", estimate_fields<Statement>()).size(), table("estimates").columns.size());
  EXPECT_EQ(in_table_order("predictions", prediction_fields<Statement>()).size(), table("predictions").columns.size());
  EXPECT_EQ(in_table_order("parasitic_estimates", parasitic_fields<Statement>()).size(),
            table("parasitic_estimates").columns.size());
  EXPECT_EQ(in_table_order("events", event_fields<Statement>()).size(), table("events").columns.size());
  EXPECT_EQ(in_table_order("steps", step_fields<Statement>()).size(), table("steps").columns.size());
  try {
    (void)in_table_order("samples", sample_fields<Statement>().first(3));
    FAIL() << "a described column without a field was accepted";
  } catch (const std::logic_error& e) {
    EXPECT_NE(std::string(e.what()).find("samples.cycler_current_a is described"), std::string::npos) << e.what();
  }
  EXPECT_THROW((void)in_table_order("events", sample_fields<Statement>()), std::logic_error);
}

TEST(Tables, TheOutcomeCheckAllowsEveryOutcomeAndTheDescriptionsCanBeLookedUp) {
  const Table& runs = table("runs");
  const int outcome = runs.index_of("outcome");
  ASSERT_GE(outcome, 0);
  const std::string check = check_clause(runs.columns[static_cast<std::size_t>(outcome)]);
  for (const RunOutcome o : all_outcomes()) EXPECT_NE(check.find(fmt::format("'{}'", to_string(o))), std::string::npos);
  EXPECT_EQ(check_clause(runs.columns[0]), "");
  EXPECT_EQ(runs.index_of("no_such_column"), -1);
  const std::string_view except[] = {"id", "campaign_id"};
  EXPECT_TRUE(runs.column_list(except).starts_with("campaign_position, experiment_name, "));
  EXPECT_EQ(runs.names(except).size(), runs.columns.size() - 2);
  EXPECT_THROW(table("no_such_table"), std::invalid_argument);
}

}  // namespace
}  // namespace hilstand::store
