// The results store on real SQLite files: durability policy (batches, events
// and run rows at once), identity and schema checks, migration, interrupted
// runs, and write failures surfacing as errors.

#include "store/results_store.h"

#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "store/results_reader.h"
#include "store/schema.h"
#include "store/sha256.h"
#include "support/temp_dir.h"

namespace hilstand::store {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

const std::chrono::system_clock::time_point kStart{std::chrono::seconds(1'800'000'000)};

RunHeader header(const std::string& name = "paper-nominal") {
  RunHeader h;
  h.experiment_name = name;
  h.experiment_path = "experiments/" + name + ".toml";
  h.experiment_text = "[experiment]\nname = \"" + name + "\"\n";
  h.hilstand_version = "0.1.0";
  h.stand_identity = "hilstand-sim test";
  h.started_at = kStart;
  h.seed = 7;
  return h;
}

SampleRow sample(double t) {
  SampleRow s;
  s.time_s = t;
  s.set_current_a = 20;
  s.cycler_current_a = 19.9;
  s.battery_current_a = 19.9;
  s.string_voltage_v = 40 - 0.001 * t;
  s.pack_voltage_v[0] = 20 - 0.0005 * t;
  s.pack_voltage_v[1] = 20 - 0.0005 * t;
  return s;
}

// A second, independent connection: what another process would see.
std::int64_t count(const std::string& path, const std::string& sql) {
  Database db(path, OpenMode::kReadOnly);
  return db.scalar_int(sql, "counting");
}

class StoreTest : public ::testing::Test {
 protected:
  testing::TempDir dir;  // before db_path, which is made from it
  std::string db_path = dir.file("results.db");
};

TEST_F(StoreTest, NewDatabaseHasIdentityWalAndSchema) {
  {
    ResultsStore store(db_path);
    EXPECT_TRUE(store.open_report().created);
    EXPECT_EQ(store.open_report().schema_version_found, 0);
  }
  Database db(db_path, OpenMode::kReadOnly);
  EXPECT_EQ(db.scalar_int("PRAGMA application_id", "id"), kApplicationId);
  EXPECT_EQ(db.scalar_int("PRAGMA user_version", "version"), kSchemaVersion);
  EXPECT_EQ(std::get<std::string>(db.scalar("PRAGMA journal_mode", "mode")), "wal");
}

TEST_F(StoreTest, RunHeaderIsCommittedAtOnceWithTheFileHash) {
  ResultsStore store(db_path);
  const RunHeader h = header();
  const std::int64_t id = store.begin_run(h);
  Database db(db_path, OpenMode::kReadOnly);
  Statement s(db, "SELECT outcome, experiment_sha256, started_at_utc, seed FROM runs WHERE id = ?", "reading");
  s.bind(1, id);
  ASSERT_TRUE(s.step());
  EXPECT_EQ(s.column_text(0), "running");
  EXPECT_EQ(s.column_text(1), sha256_hex(h.experiment_text));
  EXPECT_EQ(s.column_text(2), "2027-01-15T08:00:00.000Z");
  EXPECT_EQ(s.column_int(3), 7);
}

TEST_F(StoreTest, SamplesAreCommittedInBatchesOfAboutOneSecondOfRunTime) {
  ResultsStore store(db_path);
  const std::int64_t run = store.begin_run(header());
  for (int i = 0; i < 10; ++i) store.add_sample(run, sample(i * 0.1));  // 0.0 .. 0.9 s
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM samples"), 0);
  EXPECT_EQ(store.write_status().rows_pending(), 10);
  store.add_sample(run, sample(1.0));  // the batch now spans 1 s
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM samples"), 11);
  EXPECT_TRUE(store.write_status().all_committed());
  for (int i = 11; i < 25; ++i) store.add_sample(run, sample(i * 0.1));
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM samples"), 22);
  store.flush();
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM samples"), 25);
  EXPECT_EQ(store.write_status().rows_added, 25);
  EXPECT_EQ(store.write_status().rows_committed, 25);
}

TEST_F(StoreTest, BatchIntervalIsConfigurable) {
  StoreOptions options;
  options.batch_interval_s = 0.5;
  ResultsStore store(db_path, options);
  const std::int64_t run = store.begin_run(header());
  for (int i = 0; i <= 5; ++i) store.add_sample(run, sample(i * 0.1));
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM samples"), 6);
}

TEST_F(StoreTest, EventIsCommittedAtOnceTogetherWithTheRowsBeforeIt) {
  ResultsStore store(db_path);
  const std::int64_t run = store.begin_run(header());
  for (int i = 0; i < 3; ++i) store.add_sample(run, sample(i * 0.1));
  store.add_estimate(run, {0.2, 1, 0.99, 0.01, 20.0, 0.001, 0.2});
  store.add_event(run, {0.2, EventKind::kRelaySwitch, "closed 10 ohm"});
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM samples"), 3);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM estimates"), 1);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM events WHERE kind = 'relay_switch'"), 1);
}

TEST_F(StoreTest, EndRunCommitsEveryBufferedRowAndTheOutcome) {
  ResultsStore store(db_path);
  const std::int64_t run = store.begin_run(header());
  for (int i = 0; i < 5; ++i) store.add_sample(run, sample(i * 0.1));
  store.add_parasitic(run, {0.4, 0.5, 40.0, 39.0});
  store.end_run(run, RunOutcome::kCompleted, "profile done", kStart + std::chrono::seconds(810));
  EXPECT_TRUE(store.write_status().all_committed());
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM samples"), 5);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM parasitic_estimates"), 1);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM runs WHERE outcome = 'completed' AND ended_at_utc IS NOT NULL"), 1);
  EXPECT_THROW(store.end_run(run, RunOutcome::kFailed, "again", kStart), StoreError);  // already ended
  const std::int64_t other = store.begin_run(header());
  EXPECT_THROW(store.end_run(other, RunOutcome::kRunning, "", kStart), StoreError);
}

TEST_F(StoreTest, SecondWriterIsRefusedWhileTheFirstIsOpen) {
  auto first = std::make_unique<ResultsStore>(db_path);
  EXPECT_TRUE(writer_active(db_path));
  try {
    ResultsStore second(db_path);
    FAIL() << "second writer opened";
  } catch (const StoreError& e) {
    EXPECT_THAT(e.what(), HasSubstr("another hilstand process is writing"));
  }
  first.reset();
  EXPECT_FALSE(writer_active(db_path));
  EXPECT_NO_THROW(ResultsStore again(db_path));
}

// The writer killed with SIGKILL mid-run: its committed batches survive, at
// most one batch (about 1 s) is lost, and the next writer marks the run
// interrupted and checks the file.
TEST_F(StoreTest, RunLeftOpenByAKilledWriterIsMarkedInterrupted) {
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    try {
      ResultsStore store(db_path);
      const std::int64_t run = store.begin_run(header());
      for (int i = 0; i < 25; ++i) store.add_sample(run, sample(i * 0.1));  // 0.0 .. 2.4 s
      const char id = static_cast<char>(run);
      if (::write(ready[1], &id, 1) != 1) ::_exit(3);
      ::pause();  // killed here, with 4 samples still buffered
    } catch (...) {
    }
    ::_exit(2);
  }
  ::close(ready[1]);
  char id = 0;
  ASSERT_EQ(::read(ready[0], &id, 1), 1);
  ::kill(child, SIGKILL);
  int status = 0;
  ::waitpid(child, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status));
  ::close(ready[0]);

  {
    ResultsReader reader(db_path);  // before anyone writes: shown as interrupted, not "running"
    const auto runs = reader.list_runs();
    ASSERT_EQ(runs.size(), 1u);
    EXPECT_EQ(runs[0].outcome, RunOutcome::kInterrupted);
  }
  ResultsStore store(db_path);
  EXPECT_THAT(store.open_report().interrupted_runs, ElementsAre(id));
  EXPECT_EQ(store.open_report().quick_check, "ok");
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM runs WHERE outcome = 'interrupted' AND ended_at_utc IS NULL "
                           "AND end_kind = 'interrupted'"),
            1);
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM samples"), 22);  // batches at 1.0 s and 2.0 s
  EXPECT_EQ(count(db_path, "SELECT CAST(ROUND(MAX(time_s) * 10) AS INTEGER) FROM samples"), 21);
}

TEST_F(StoreTest, AnotherProgramsDatabaseIsRefusedAndLeftAlone) {
  {
    Database other(db_path, OpenMode::kReadWriteCreate);
    other.exec("CREATE TABLE accounts (id INTEGER); PRAGMA application_id = 1234;", "making a foreign file");
  }
  try {
    ResultsStore store(db_path);
    FAIL() << "opened";
  } catch (const StoreError& e) {
    EXPECT_THAT(e.what(), HasSubstr("not a hilstand results database"));
    EXPECT_THAT(e.what(), HasSubstr(db_path));
  }
  EXPECT_THROW(ResultsReader reader(db_path), StoreError);
  Database check(db_path, OpenMode::kReadOnly);
  EXPECT_EQ(std::get<std::string>(check.scalar("PRAGMA journal_mode", "mode")), "delete");
  EXPECT_EQ(check.scalar_int("SELECT COUNT(*) FROM sqlite_schema", "schema"), 1);
}

TEST_F(StoreTest, SqliteFileWithoutApplicationIdButWithTablesIsRefused) {
  {
    Database other(db_path, OpenMode::kReadWriteCreate);
    other.exec("CREATE TABLE notes (t TEXT)", "making a foreign file");
  }
  EXPECT_THROW(ResultsStore store(db_path), StoreError);
}

TEST_F(StoreTest, TextFileIsRefused) {
  std::ofstream(db_path) << "time_s,current_a\n0,1\n";
  EXPECT_THROW(ResultsStore store(db_path), StoreError);
}

TEST_F(StoreTest, NewerSchemaIsRefused) {
  {
    Database newer(db_path, OpenMode::kReadWriteCreate);
    newer.exec(migration_sql(1), "v1");
    newer.exec(fmt::format("PRAGMA application_id = {}; PRAGMA user_version = {};", kApplicationId,
                           kSchemaVersion + 1),
               "marking newer");
  }
  try {
    ResultsStore store(db_path);
    FAIL() << "opened";
  } catch (const StoreError& e) {
    EXPECT_THAT(e.what(), HasSubstr("newer hilstand"));
  }
  EXPECT_THROW(ResultsReader reader(db_path), StoreError);
  EXPECT_EQ(count(db_path, "PRAGMA user_version"), kSchemaVersion + 1);
}

// A version-1 database as an older hilstand left it: no parasitic table, no
// seed or settings column, no views.
void make_v1_database(const std::string& path) {
  Database v1(path, OpenMode::kReadWriteCreate);
  v1.exec(migration_sql(1), "v1 schema");
  v1.exec(fmt::format("PRAGMA application_id = {}; PRAGMA user_version = 1;", kApplicationId), "v1 identity");
  v1.exec(
      "INSERT INTO runs (id, experiment_name, experiment_path, experiment_text, experiment_sha256, hilstand_version, "
      "stand_identity, started_at_utc, ended_at_utc, outcome, reason) VALUES (1, 'old-run', 'old.toml', '', '', "
      "'0.0.9', 'bench 1', '2026-01-01T00:00:00.000Z', '2026-01-01T00:13:30.000Z', 'completed', 'profile done');"
      "INSERT INTO samples (run_id, time_s, pack1_voltage_v) VALUES (1, 0.0, 20.0), (1, 0.1, 19.9);",
      "v1 data");
}

TEST_F(StoreTest, OlderSchemaIsMigratedKeepingItsData) {
  make_v1_database(db_path);
  {
    ResultsStore store(db_path);
    EXPECT_TRUE(store.open_report().migrated);
    EXPECT_EQ(store.open_report().schema_version_found, 1);
    EXPECT_TRUE(store.open_report().interrupted_runs.empty());
    const std::int64_t run = store.begin_run(header("new-run"));
    store.add_parasitic(run, {1.0, 0.4, 50.0, 50.0});
    store.end_run(run, RunOutcome::kCompleted, "profile done", kStart);
  }
  EXPECT_EQ(count(db_path, "PRAGMA user_version"), kSchemaVersion);
  ResultsReader reader(db_path);
  const auto runs = reader.list_runs();
  ASSERT_EQ(runs.size(), 2u);
  EXPECT_EQ(runs[0].name, "old-run");
  EXPECT_EQ(runs[0].outcome, RunOutcome::kCompleted);
  EXPECT_DOUBLE_EQ(*runs[0].duration_s, 0.1);
  EXPECT_FALSE(runs[0].seed.has_value());
  EXPECT_DOUBLE_EQ(*runs[1].rp_estimate_ohm, 50.0);
}

TEST_F(StoreTest, ReaderMigratesAnOlderSchemaBeforeReading) {
  make_v1_database(db_path);
  ResultsReader reader(db_path);
  EXPECT_EQ(reader.list_runs().size(), 1u);
  EXPECT_EQ(count(db_path, "PRAGMA user_version"), kSchemaVersion);
}

TEST_F(StoreTest, EmptyFileBecomesANewDatabase) {
  std::ofstream(db_path).close();  // zero bytes: a valid, empty SQLite database (version 0)
  EXPECT_THROW(ResultsReader reader(db_path), StoreError);  // nothing recorded yet
  ResultsStore store(db_path);
  EXPECT_TRUE(store.open_report().created);
}

// Tests run as root, where file permissions do not stop writes; a file-size
// limit (RLIMIT_FSIZE) does, exactly as a full disk would (EFBIG).
class FileSizeLimit {
 public:
  explicit FileSizeLimit(rlim_t bytes) {
    ::signal(SIGXFSZ, SIG_IGN);  // get EFBIG instead of being killed
    ::getrlimit(RLIMIT_FSIZE, &old_);
    rlimit limit = old_;
    limit.rlim_cur = bytes;
    ::setrlimit(RLIMIT_FSIZE, &limit);
  }
  ~FileSizeLimit() { ::setrlimit(RLIMIT_FSIZE, &old_); }
  FileSizeLimit(const FileSizeLimit&) = delete;
  FileSizeLimit& operator=(const FileSizeLimit&) = delete;

 private:
  rlimit old_{};
};

TEST_F(StoreTest, DiskFullMidRunRaisesAClearErrorAndKeepsTheRowsPending) {
  StoreOptions options;
  options.batch_interval_s = 1e9;  // commit only when asked
  options.max_batch_rows = 1'000'000;
  ResultsStore store(db_path, options);
  const std::int64_t run = store.begin_run(header());
  for (int i = 0; i < 100; ++i) store.add_sample(run, sample(i * 0.1));
  store.flush();
  const auto size = [](const std::string& p) {
    std::error_code ec;
    const auto s = std::filesystem::file_size(p, ec);
    return ec ? 0 : s;
  };
  {
    FileSizeLimit limit(std::max(size(db_path), size(db_path + "-wal")) + 4096);
    for (int i = 100; i < 20100; ++i) store.add_sample(run, sample(i * 0.1));  // about 1.5 MB of pages
    try {
      store.flush();
      FAIL() << "the commit succeeded beyond the file-size limit";
    } catch (const StoreError& e) {
      EXPECT_THAT(e.what(), HasSubstr(db_path));
      EXPECT_THAT(e.what(), HasSubstr("committing 20000 buffered rows"));
      EXPECT_NE(e.sqlite_code(), 0);
    }
    EXPECT_EQ(store.write_status().rows_pending(), 20000);
    EXPECT_FALSE(store.write_status().all_committed());
    EXPECT_EQ(store.write_status().failed_commits, 1);
    EXPECT_THROW(store.end_run(run, RunOutcome::kCompleted, "profile done", kStart), StoreError);
  }
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM samples"), 100);  // the earlier batch is intact
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM runs WHERE ended_at_utc IS NULL"), 1);
  // Once there is room again, the same rows commit: nothing was dropped.
  store.end_run(run, RunOutcome::kFailed, "store full, recovered", kStart);
  EXPECT_TRUE(store.write_status().all_committed());
  EXPECT_EQ(count(db_path, "SELECT COUNT(*) FROM samples"), 20100);
}

TEST_F(StoreTest, SizeCapGivesSqliteFullWithAHint) {
  StoreOptions options;
  options.max_size_bytes = 256 * 1024;
  options.batch_interval_s = 1e9;
  options.max_batch_rows = 1'000'000;
  ResultsStore store(db_path, options);
  const std::int64_t run = store.begin_run(header());
  for (int i = 0; i < 20000; ++i) store.add_sample(run, sample(i * 0.1));
  try {
    store.flush();
    FAIL() << "no error beyond the size cap";
  } catch (const StoreError& e) {
    EXPECT_EQ(e.sqlite_code() & 0xff, SQLITE_FULL);
    EXPECT_THAT(e.what(), HasSubstr("full"));
  }
  EXPECT_EQ(store.write_status().rows_pending(), 20000);
}

}  // namespace
}  // namespace hilstand::store
