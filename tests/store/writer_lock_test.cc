// The writer lock holds for the file, whatever name reaches it; a new database
// appears complete or not at all; `query` leaves nothing beside a closed file,
// refuses pragmas in every form, streams and can be stopped.

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <set>

#include "store/results_reader.h"
#include "store/results_store.h"
#include "store/schema.h"
#include "support/temp_dir.h"

namespace hilstand::store {
namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

const std::chrono::system_clock::time_point kStart{std::chrono::seconds(1'800'000'000)};

RunHeader header() {
  RunHeader h;
  h.experiment_name = "lock";
  h.experiment_path = "lock.toml";
  h.experiment_text = "text";
  h.hilstand_version = "0.4.0";
  h.stand_identity = "sim";
  h.started_at = kStart;
  return h;
}

std::set<std::string> listing(const fs::path& dir) {
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.insert(e.path().filename().string());
  return names;
}

std::string bytes_of(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

class WriterLockTest : public ::testing::Test {
 protected:
  testing::TempDir dir;
  std::string db_path = dir.file("results.db");
  fs::path dir_path = fs::path(db_path).parent_path();

  void expect_second_writer_refused(const std::string& other_name) {
    try {
      ResultsStore second(other_name);
      FAIL() << "a second writer opened the same file as " << other_name;
    } catch (const StoreError& e) {
      EXPECT_THAT(e.what(), HasSubstr("another hilstand process is writing"));
    }
  }
};

TEST_F(WriterLockTest, ASecondWriterThroughAHardLinkIsRefused) {
  { ResultsStore create(db_path); }
  const std::string link = dir.file("link.db");
  fs::create_hard_link(db_path, link);
  ResultsStore first(db_path);
  EXPECT_TRUE(writer_active(link));
  expect_second_writer_refused(link);
}

TEST_F(WriterLockTest, ASecondWriterThroughASymlinkIsRefusedEitherWay) {
  { ResultsStore create(db_path); }
  const std::string link = dir.file("sym.db");
  fs::create_symlink(db_path, link);
  {
    ResultsStore first(link);
    EXPECT_TRUE(writer_active(db_path));
    expect_second_writer_refused(db_path);
  }
  EXPECT_FALSE(writer_active(db_path));
  ResultsStore first(db_path);
  expect_second_writer_refused(link);
}

TEST_F(WriterLockTest, ALiveDatabaseIsReadByItsWritersNameAndRefusedThroughAHardLink) {
  { ResultsStore create(db_path); }
  const std::string link = dir.file("link.db");
  fs::create_hard_link(db_path, link);
  ResultsStore writer(db_path);
  writer.begin_run(header());
  EXPECT_TRUE(writer_active(link));
  {
    ResultsReader reader(db_path);  // the writer's own name
    ASSERT_EQ(reader.list_runs().size(), 1u);
    EXPECT_EQ(reader.list_runs()[0].outcome, RunOutcome::kRunning);
  }
  // SQLite names the WAL after the path, so through another name the live
  // rows are out of sight: refused with the reason, not a disk I/O error.
  try {
    ResultsReader reader(link);
    FAIL() << "a reader opened a live database through another name";
  } catch (const StoreError& e) {
    EXPECT_THAT(e.what(), HasSubstr("a writer is active through another of its 2 names"));
  }
}

TEST_F(WriterLockTest, ANewDatabaseAppearsCompleteAndLeavesNoTemporaryFile) {
  {
    ResultsStore store(db_path);
    EXPECT_TRUE(store.open_report().created);
    EXPECT_EQ(store.open_report().schema_version_found, 0);
  }
  EXPECT_EQ(listing(dir_path), std::set<std::string>{"results.db"});
  Database db(db_path, OpenMode::kReadOnly);
  EXPECT_EQ(db.scalar_int("PRAGMA application_id", "id"), kApplicationId);
  EXPECT_EQ(db.scalar_int("PRAGMA user_version", "version"), kSchemaVersion);
}

TEST_F(WriterLockTest, WhatAKilledCreationLeftIsRemovedButALiveCreationIsLeftAlone) {
  const std::string prefix = creation_temp_prefix(db_path);
  EXPECT_EQ(fs::path(prefix).filename().string(), ".results.db.creating-");
  std::ofstream(prefix + "dead01") << "half a database";
  std::ofstream(prefix + "dead01-journal") << "its journal";
  // A creation still in progress holds the writer lock on its temporary file.
  const std::string live = prefix + "live02";
  std::ofstream(live) << "";
  const int fd = ::open(live.c_str(), O_RDWR | O_CLOEXEC);
  ASSERT_GE(fd, 0);
  struct flock lock {};
  lock.l_type = F_WRLCK;
  lock.l_whence = SEEK_SET;
  lock.l_start = off_t{1} << 62;
  lock.l_len = 1;
  ASSERT_EQ(::fcntl(fd, F_OFD_SETLK, &lock), 0);
  { ResultsStore store(db_path); }
  EXPECT_FALSE(fs::exists(prefix + "dead01"));
  EXPECT_FALSE(fs::exists(prefix + "dead01-journal"));
  EXPECT_TRUE(fs::exists(live));
  ::close(fd);
  { ResultsReader reader(db_path); }  // the reader never looks at those names
}

// A writer killed by SIGKILL at 40 moments while it creates the file (forked,
// 0 to 195 ms after the fork): no file, or one the reader accepts.
TEST_F(WriterLockTest, AWriterKilledWhileCreatingTheFileLeavesNoFileOrACompleteOne) {
  int files = 0, refused = 0;
  for (int i = 0; i < 40; ++i) {
    const fs::path sub = dir_path / ("k" + std::to_string(i));
    fs::create_directories(sub);
    const std::string path = (sub / "results.db").string();
    const pid_t child = ::fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
      try {
        ResultsStore store(path);
      } catch (...) {
      }
      ::_exit(0);
    }
    ::usleep(static_cast<useconds_t>(5000 * i));
    ::kill(child, SIGKILL);
    ::waitpid(child, nullptr, 0);
    if (!fs::exists(path)) continue;
    ++files;
    try {
      ResultsReader reader(path);
      reader.list_runs();
    } catch (const StoreError& e) {
      ++refused;
      ADD_FAILURE() << "kill " << i << ": " << e.what();
    }
  }
  std::cout << "forked writer killed during creation: 40 kills, " << files << " left a file, " << refused
            << " refused\n";
  EXPECT_EQ(refused, 0);
}

TEST_F(WriterLockTest, AQueryLeavesAClosedDatabaseAsItFoundIt) {
  {
    ResultsStore store(db_path);
    const auto run = store.begin_run(header());
    store.end_run(run, RunOutcome::kCompleted, "done", kStart);
  }
  const auto before = listing(dir_path);
  ASSERT_EQ(before, std::set<std::string>{"results.db"});
  const std::string content = bytes_of(db_path);
  {
    ResultsReader reader(db_path);
    EXPECT_EQ(reader.query("SELECT COUNT(*) FROM runs").rows.size(), 1u);
    EXPECT_EQ(reader.list_runs().size(), 1u);
  }
  EXPECT_EQ(listing(dir_path), before);
  EXPECT_EQ(bytes_of(db_path), content);
}

TEST_F(WriterLockTest, AQueryWorksBesideAWriterAndLeavesItsWalInPlace) {
  ResultsStore store(db_path);
  const auto run = store.begin_run(header());
  {
    ResultsReader reader(db_path);
    EXPECT_EQ(reader.query("SELECT COUNT(*) AS n FROM runs WHERE outcome = 'running'").rows[0][0], Value(std::int64_t{1}));
  }
  EXPECT_TRUE(fs::exists(db_path + "-wal"));  // still the writer's
  store.end_run(run, RunOutcome::kCompleted, "done", kStart);
  ResultsReader reader(db_path);
  EXPECT_EQ(reader.list_runs()[0].outcome, RunOutcome::kCompleted);
}

TEST_F(WriterLockTest, PragmasAreRefusedWhateverTheirCaseOrForm) {
  { ResultsStore store(db_path); }
  ResultsReader reader(db_path);
  for (const char* sql : {"PRAGMA query_only = 0", "PrAgMa Query_Only = 0", "  /* a comment */ pragma user_version",
                          "-- a line comment\n\tPRAGMA journal_mode = DELETE", "SELECT * FROM pragma_journal_mode",
                          "select * from PRAGMA_QUERY_ONLY", "SELECT * FROM pragma_user_version",
                          "WITH x AS (SELECT * FROM pragma_schema_version) SELECT * FROM x"}) {
    SCOPED_TRACE(sql);
    EXPECT_THROW(reader.query(sql), StoreError);
  }
  // Describing the schema is allowed.
  const auto columns = reader.query("SELECT name FROM pragma_table_info('runs') WHERE name = 'outcome'");
  EXPECT_EQ(columns.rows.size(), 1u);
  Database check(db_path, OpenMode::kReadOnly);
  EXPECT_EQ(check.scalar_int("PRAGMA user_version", "version"), kSchemaVersion);
}

// Counts the rows it is given and keeps none.
class CountingSink : public RowSink {
 public:
  void columns(const std::vector<std::string>& names) override { column_count = names.size(); }
  void row(const std::vector<Value>& values) override {
    ++rows;
    last = values[0];
  }
  void end() override { ended = true; }
  std::size_t column_count = 0, rows = 0;
  Value last;
  bool ended = false;
};

TEST_F(WriterLockTest, QueryRowsGoToTheSinkAsTheyAreStepped) {
  { ResultsStore store(db_path); }
  ResultsReader reader(db_path);
  CountingSink sink;
  reader.query("WITH RECURSIVE c(x) AS (SELECT 1 UNION ALL SELECT x + 1 FROM c LIMIT 100000) SELECT x, 'r' || x FROM c",
               sink);
  EXPECT_EQ(sink.column_count, 2u);
  EXPECT_EQ(sink.rows, 100000u);
  EXPECT_EQ(sink.last, Value(std::int64_t{100000}));
  EXPECT_TRUE(sink.ended);
}

TEST_F(WriterLockTest, AQueryIsInterruptedWhenItsStopSaysSo) {
  { ResultsStore store(db_path); }
  ResultsReader reader(db_path);
  CountingSink sink;
  int asked = 0;
  try {
    // Endless without the stop.
    reader.query("WITH RECURSIVE c(x) AS (SELECT 1 UNION ALL SELECT x + 1 FROM c) SELECT COUNT(*) FROM c", sink,
                 [&] { return ++asked >= 50; });
    FAIL() << "the query was not stopped";
  } catch (const StoreError& e) {
    EXPECT_EQ(e.sqlite_code() & 0xff, SQLITE_INTERRUPT);
  }
  EXPECT_EQ(asked, 50);
  // The connection is usable again, with no stop left behind.
  EXPECT_EQ(reader.query("SELECT 1").rows.size(), 1u);
}

}  // namespace
}  // namespace hilstand::store
