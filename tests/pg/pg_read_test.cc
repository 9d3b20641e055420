// The read path on PostgreSQL, on a real server (TestPostgres): the
// paper campaign recorded by the real `hilstand run` into SQLite, forwarded
// into PostgreSQL by the real `hilstand sync`, then read back with the real `hilstand` through
// both engines: runs, show, export, report and metrics give the same content.
// Also `query` in a read-only transaction with a statement timeout, a
// read-only analyst role, reprocess writing its analysis into PostgreSQL, and
// the errors a user meets (a malformed URL, no server, a database that is not
// a hilstand one).

#include <fcntl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <regex>
#include <string>

#include "pg/pg_connection.h"
#include "pg/pg_query.h"
#include "support/pg_server.h"
#include "support/shell_command.h"

namespace {

using ::testing::HasSubstr;
using ::testing::Not;
namespace fs = std::filesystem;
using hilstand::testing::CommandResult;

std::string source(const std::string& rel) { return std::string(HILSTAND_SOURCE_DIR) + "/" + rel; }
std::string hilstand() { return std::string(HILSTAND_BINARY_DIR) + "/bin/hilstand"; }

// stdout and stderr together.
CommandResult run(const std::string& args) {
  return hilstand::testing::run_shell("timeout -s KILL 300 " + hilstand() + " " + args);
}
// stdout alone (what is compared across engines), and the exit status.
CommandResult out(const std::string& args) {
  return hilstand::testing::run_shell("(timeout -s KILL 300 " + hilstand() + " " + args + " 2>/dev/null)");
}

TEST(PgPlaceholders, BecomeNumberedParametersOutsideQuotesAndComments) {
  using hilstand::pg::translate_placeholders;
  EXPECT_EQ(translate_placeholders("SELECT * FROM runs WHERE id = ? AND name = ?"),
            "SELECT * FROM runs WHERE id = $1 AND name = $2");
  EXPECT_EQ(translate_placeholders("WHERE run_id = ?1 AND (analysis_id IS NULL OR analysis_id = ?2) OR x = ?1"),
            "WHERE run_id = $1 AND (analysis_id IS NULL OR analysis_id = $2) OR x = $1");
  EXPECT_EQ(translate_placeholders("SELECT '?', 'it''s ?', \"odd?col\" -- what?\nFROM t /* ? */ WHERE a = ?"),
            "SELECT '?', 'it''s ?', \"odd?col\" -- what?\nFROM t /* ? */ WHERE a = $1");
  EXPECT_EQ(translate_placeholders("a = ?2 AND b = ?"), "a = $2 AND b = $3");
}

// Peak resident set (KiB) of `hilstand args...`, its stdout thrown away; -1 when it failed.
long peak_rss_kib(const std::vector<std::string>& args) {
  std::vector<std::string> argv = {hilstand()};
  argv.insert(argv.end(), args.begin(), args.end());
  std::vector<char*> c;
  for (auto& a : argv) c.push_back(a.data());
  c.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int null = ::open("/dev/null", O_WRONLY);
    ::dup2(null, 1);
    ::execv(c[0], c.data());
    ::_exit(127);
  }
  int status = 0;
  rusage usage{};
  if (::wait4(pid, &status, 0, &usage) != pid || !WIFEXITED(status) || WEXITSTATUS(status) != 0) return -1;
  return usage.ru_maxrss;
}

std::string first_difference(const std::string& a, const std::string& b) {
  std::size_t i = 0;
  while (i < a.size() && i < b.size() && a[i] == b[i]) ++i;
  const std::size_t from = a.rfind('\n', i) == std::string::npos ? 0 : a.rfind('\n', i) + 1;
  return fmt::format("SQLite:     {}\nPostgreSQL: {}", a.substr(from, i - from + 80), b.substr(from, i - from + 80));
}

// One server, one recorded campaign, for the whole suite: the campaign takes a minute of rig time.
class PgRead : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() / fmt::format("hilstand-pgread-{}", ::getpid()));
    fs::create_directories(*dir_);
    sqlite_ = new std::string((*dir_ / "paper.db").string());
    const auto r = run("run --quiet " + source("experiments/paper-campaign.toml") + " --db " + *sqlite_);
    ASSERT_EQ(r.status, 0) << r.output;
    server_ = new hilstand::testing::TestPostgres();
    server_->create_database("results");
    url_ = new std::string(server_->url("results"));
    // The lab store's own way in: the forwarder (hilstand sync) sends the file's runs, ids kept.
    // From a copy: a file synced notes what it forwarded, which `runs` then shows of it.
    const std::string journal = (*dir_ / "journal.db").string();
    fs::copy_file(*sqlite_, journal);
    if (fs::exists(*sqlite_ + "-wal")) fs::copy_file(*sqlite_ + "-wal", journal + "-wal");
    const auto sync = run("sync --quiet --from " + journal + " --to " + *url_);
    ASSERT_EQ(sync.status, 0) << sync.output;
  }
  static void TearDownTestSuite() {
    delete server_;
    std::error_code ec;
    fs::remove_all(*dir_, ec);
    delete dir_;
    delete sqlite_;
    delete url_;
  }

  static std::string db_sqlite() { return "--db " + *sqlite_; }
  static std::string db_pg() { return "--db " + *url_; }
  // Both engines' stdout of `hilstand args`, each succeeding.
  // `mask`, when given, is replaced in both (what differs by right, e.g. when an analysis was made).
  static void expect_same(const std::string& args, const std::string& mask = "") {
    CommandResult a = out(args + " " + db_sqlite());
    CommandResult b = out(args + " " + db_pg());
    if (!mask.empty()) {
      a.output = std::regex_replace(a.output, std::regex(mask), "MASKED");
      b.output = std::regex_replace(b.output, std::regex(mask), "MASKED");
    }
    ASSERT_EQ(a.status, 0) << args << ": " << a.output;
    ASSERT_EQ(b.status, 0) << args << ": " << b.output;
    EXPECT_FALSE(a.output.empty()) << args;
    // Not EXPECT_EQ: gtest's line diff of two large outputs takes minutes.
    EXPECT_TRUE(a.output == b.output) << args << ": the outputs differ (" << a.output.size() << " and "
                                      << b.output.size() << " bytes)\n" << first_difference(a.output, b.output);
  }

  static fs::path* dir_;
  static std::string* sqlite_;
  static std::string* url_;
  static hilstand::testing::TestPostgres* server_;
};

fs::path* PgRead::dir_ = nullptr;
std::string* PgRead::sqlite_ = nullptr;
std::string* PgRead::url_ = nullptr;
hilstand::testing::TestPostgres* PgRead::server_ = nullptr;

TEST_F(PgRead, RunsAndShowGiveTheSameContentAsSqlite) {
  expect_same("runs");
  expect_same("runs --format json");
  for (int run_id = 1; run_id <= 4; ++run_id) expect_same(fmt::format("show {}", run_id));
  const CommandResult r = out("runs " + db_pg());
  EXPECT_THAT(r.output, HasSubstr("paper-rp1"));
}

// merge into the lab store goes through the forwarder's copy: the server then
// reads as the file does, and merging again adds nothing.
TEST_F(PgRead, MergeIntoTheLabStoreGivesTheFilesContentAndMergingAgainAddsNothing) {
  server_->create_database("merged");
  const std::string merged = server_->url("merged");
  const CommandResult first = run("merge " + *sqlite_ + " -o " + merged);
  ASSERT_EQ(first.status, 0) << first.output;
  EXPECT_THAT(first.output, HasSubstr("4 run(s) added, 0 already in"));
  for (const std::string args : {"runs", "show 2", "export 3 --table samples --format csv",
                                 "export 4 --table parasitic --format csv", "export 1 --table events --format json"}) {
    const CommandResult a = out(args + " " + db_sqlite());
    const CommandResult b = out(args + " --db " + merged);
    ASSERT_EQ(b.status, 0) << args << ": " << b.output;
    EXPECT_TRUE(a.output == b.output) << args << "\n" << first_difference(a.output, b.output);
  }
  const CommandResult again = run("merge " + *sqlite_ + " -o " + merged);
  ASSERT_EQ(again.status, 0) << again.output;
  EXPECT_THAT(again.output, HasSubstr("0 run(s) added, 4 already in"));
  EXPECT_THAT(again.output, HasSubstr("(0 rows)"));
}

TEST_F(PgRead, ExportGivesTheSameRowsAsSqlite) {
  for (int run_id = 1; run_id <= 4; ++run_id) {
    for (const char* table : {"samples", "events", "estimates", "predictions", "parasitic", "steps"}) {
      for (const char* format : {"csv", "json"}) {
        if (std::string(table) == "steps" && std::string(format) == "csv") continue;  // a profile run has none
        expect_same(fmt::format("export {} --table {} --format {}", run_id, table, format));
      }
    }
  }
}

TEST_F(PgRead, TheCampaignsReportAndMetricsAreTheSameAsFromSqlite) {
  expect_same("metrics --campaign 1");
  expect_same("metrics --campaign 1 --format json");
  expect_same("metrics 2 3");
  const std::string a = (*dir_ / "sqlite.html").string(), b = (*dir_ / "pg.html").string();
  ASSERT_EQ(run("report --campaign 1 -o " + a + " " + db_sqlite()).status, 0);
  const CommandResult r = run("report --campaign 1 -o " + b + " " + db_pg());
  ASSERT_EQ(r.status, 0) << r.output;
  auto read = [](const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(in), {});
  };
  // The report names the database it was made from; everything else is the same.
  std::string html_sqlite = read(a), html_pg = read(b);
  ASSERT_GT(html_sqlite.size(), 10000u);
  EXPECT_THAT(html_pg, HasSubstr(*url_));
  auto unnamed = [](std::string html, const std::string& db) {
    for (std::size_t at = html.find(db); at != std::string::npos; at = html.find(db, at)) html.replace(at, db.size(), "DB");
    return html;
  };
  EXPECT_TRUE(unnamed(html_sqlite, *sqlite_) == unnamed(html_pg, *url_)) << "the reports differ";
}

TEST_F(PgRead, HilstandDbInTheEnvironmentIsUsedWhenDbIsNotGiven) {
  const CommandResult a = out("runs " + db_pg());
  const CommandResult b = hilstand::testing::run_shell("(HILSTAND_DB=" + *url_ + " " + hilstand() + " runs 2>/dev/null)");
  ASSERT_EQ(b.status, 0) << b.output;
  EXPECT_EQ(a.output, b.output);
  // --db wins over the environment.
  const CommandResult c =
      hilstand::testing::run_shell("(HILSTAND_DB=postgresql://nobody@127.0.0.1:1/x " + hilstand() + " runs " + db_sqlite() + " 2>/dev/null)");
  EXPECT_EQ(c.status, 0);
  EXPECT_EQ(a.output, c.output);
}

TEST_F(PgRead, QueryReadsButAWriteIsRefusedAndARunawayQueryIsCancelled) {
  const CommandResult ok = run("query \"SELECT id, experiment_name FROM run_summary ORDER BY id\" --format csv " + db_pg());
  ASSERT_EQ(ok.status, 0) << ok.output;
  EXPECT_THAT(ok.output, HasSubstr("4,paper-rp1"));
  EXPECT_EQ(ok.output, out("query \"SELECT id, experiment_name FROM run_summary ORDER BY id\" --format csv " + db_sqlite()).output);

  const CommandResult del = run("query \"DELETE FROM events\" " + db_pg());
  EXPECT_EQ(del.status, 2) << del.output;
  EXPECT_THAT(del.output, HasSubstr("only reads"));
  // A write hidden in a WITH reaches the server, which refuses it in the read-only transaction.
  const CommandResult hidden =
      run("query \"WITH gone AS (DELETE FROM events RETURNING 1) SELECT COUNT(*) FROM gone\" " + db_pg());
  EXPECT_EQ(hidden.status, 2) << hidden.output;
  EXPECT_THAT(hidden.output, HasSubstr("read-only transaction"));
  // Several statements in one are refused by the server (no COMMIT; DELETE ...).
  const CommandResult two = run("query \"SELECT 1; DELETE FROM events\" " + db_pg());
  EXPECT_EQ(two.status, 2) << two.output;
  // (Named: an unnamed COUNT(*) is "count" on PostgreSQL, "COUNT(*)" on SQLite.)
  EXPECT_EQ(out("query \"SELECT COUNT(*) AS n FROM events\" --format csv " + db_pg()).output,
            out("query \"SELECT COUNT(*) AS n FROM events\" --format csv " + db_sqlite()).output);

  const auto started = std::chrono::steady_clock::now();
  const CommandResult slow = run("query \"SELECT pg_sleep(30)\" --timeout 0.5 " + db_pg());
  EXPECT_LT(std::chrono::steady_clock::now() - started, std::chrono::seconds(10));
  EXPECT_EQ(slow.status, 1) << slow.output;
  EXPECT_THAT(slow.output, HasSubstr("--timeout 0.5"));
}

// `hilstand query` on PostgreSQL hands rows on as the server sends them (single-row mode), as on SQLite.
TEST_F(PgRead, QueryPeakMemoryDoesNotGrowWithTheNumberOfRows) {
  auto rows = [&](int n) {
    return peak_rss_kib({"query", fmt::format("SELECT g, md5(g::text) AS h FROM generate_series(1, {}) g", n),
                         "--format", "csv", "--db", *url_});
  };
  const long small = rows(10000), large = rows(1000000);
  ASSERT_GT(small, 0);
  ASSERT_GT(large, 0);
  std::cout << "hilstand query on PostgreSQL, peak RSS: 10^4 rows " << small << " KiB, 10^6 rows " << large
            << " KiB\n";
  EXPECT_LT(large, small + 32 * 1024);  // the million rows' text alone is some 45 MB
}

// The role of src/store/SCHEMA.md ("PostgreSQL: a read-only role for analysts").
TEST_F(PgRead, TheAnalystRoleCanQueryButNotWrite) {
  std::ifstream in(source("src/store/SCHEMA.md"));
  const std::string doc((std::istreambuf_iterator<char>(in)), {});
  const std::size_t heading = doc.find("PostgreSQL: a read-only role for analysts");
  ASSERT_NE(heading, std::string::npos);
  const std::size_t begin = doc.find("```sql\n", heading), end = doc.find("```\n", begin + 7);
  ASSERT_NE(begin, std::string::npos);
  std::string sql = doc.substr(begin + 7, end - begin - 7);
  sql = std::regex_replace(sql, std::regex("DATABASE hilstand"), "DATABASE results");
  server_->psql(sql, "results");

  const std::string analyst = server_->url("results", "analyst");
  const CommandResult q = run("query \"SELECT COUNT(*) AS n FROM runs\" --format csv --db " + analyst);
  ASSERT_EQ(q.status, 0) << q.output;
  EXPECT_EQ(q.output, "n\n4\n");
  EXPECT_EQ(out("runs --db " + analyst).output, out("runs " + db_pg()).output);

  hilstand::pg::Connection db(analyst);
  try {
    db.exec("INSERT INTO campaigns (name, created_at_utc) VALUES ('x', 'now')", "writing as the analyst");
    ADD_FAILURE() << "the analyst could write";
  } catch (const hilstand::pg::PgError& e) {
    EXPECT_THAT(std::string(e.what()), ::testing::AnyOf(HasSubstr("permission denied"), HasSubstr("read-only")));
  }
  const CommandResult reprocess = run("reprocess 2 --name as-analyst --db " + analyst);
  EXPECT_NE(reprocess.status, 0) << reprocess.output;
  EXPECT_THAT(out("show 2 " + db_pg()).output, Not(HasSubstr("as-analyst")));
}

TEST_F(PgRead, ReprocessWritesItsAnalysisIntoPostgresAsIntoSqlite) {
  // The same re-analysis on both engines: the same rows, read back the same way.
  const std::string bounds = (*dir_ / "bound20.toml").string();
  std::ofstream(bounds) << "[prognoser]\nload_bound_fraction = 0.2\n";
  for (const std::string& db : {db_sqlite(), db_pg()}) {
    const CommandResult r = run("reprocess 3 --prognoser " + bounds + " --name bound20 " + db);
    ASSERT_EQ(r.status, 0) << r.output;
    EXPECT_THAT(r.output, HasSubstr("analysis"));
  }
  for (const char* table : {"estimates", "predictions", "parasitic", "events"}) {
    expect_same(fmt::format("export 3 --table {} --analysis bound20 --format csv", table));
  }
  expect_same("metrics 3 --analysis bound20");
  // A name the run already has is refused, and nothing is written.
  const CommandResult again = run("reprocess 3 --prognoser " + bounds + " --name bound20 " + db_pg());
  EXPECT_NE(again.status, 0);
  EXPECT_THAT(again.output, HasSubstr("already has an analysis named 'bound20'"));
  // The same but for when each re-analysis was made (its created_at_utc, to the millisecond).
  expect_same("show 3", R"(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d\.\d+Z)");
}

TEST(PgErrors, NameTheUrlWithoutItsPassword) {
  hilstand::testing::TestPostgres server;
  server.create_database("other");
  server.psql("CREATE ROLE lab LOGIN PASSWORD 'sesame'");
  server.psql("CREATE TABLE inventory (item TEXT)", "other");

  const CommandResult malformed = run("runs --db 'postgresql://lab:sesame@127.0.0.1:notaport/results'");
  EXPECT_EQ(malformed.status, 2) << malformed.output;
  EXPECT_THAT(malformed.output, HasSubstr("postgresql://lab@127.0.0.1:notaport/results"));
  EXPECT_THAT(malformed.output, Not(HasSubstr("sesame")));

  server.stop();
  const std::string down = fmt::format("postgresql://lab:sesame@127.0.0.1:{}/results", server.port());
  const CommandResult unreachable = run("runs --db " + down);
  EXPECT_EQ(unreachable.status, 2) << unreachable.output;
  EXPECT_THAT(unreachable.output, HasSubstr(fmt::format("postgresql://lab@127.0.0.1:{}/results", server.port())));
  EXPECT_THAT(unreachable.output, HasSubstr("connect"));
  EXPECT_THAT(unreachable.output, Not(HasSubstr("sesame")));
  server.start();

  const CommandResult foreign = run("runs --db " + server.url("other"));
  EXPECT_EQ(foreign.status, 2) << foreign.output;
  EXPECT_THAT(foreign.output, HasSubstr(server.url("other")));
  EXPECT_THAT(foreign.output, HasSubstr("not a hilstand"));
  const CommandResult report = run("report 1 -o /dev/null --db " + server.url("other"));
  EXPECT_NE(report.status, 0);
  EXPECT_THAT(report.output, HasSubstr("not a hilstand"));
}

}  // namespace
