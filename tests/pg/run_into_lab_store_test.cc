// `hilstand run --db postgresql://...` and `hilstand sync` with the real
// binaries, the simulated stand and a throwaway server: the run journals
// locally and forwards, its outcome never waits on the server, and a run made
// while the server was down reaches it with `sync`, exactly once.

#include <gtest/gtest.h>

#include <filesystem>
#include <thread>

#include "pg/pg_connection.h"
#include "report/real_campaign.h"
#include "store/sqlite.h"
#include "support/pg_server.h"

namespace hilstand::pg {
namespace {

namespace fs = std::filesystem;
using testing::hilstand_binary;
using testing::run_command;
using testing::TestPostgres;

class RunIntoLabStore : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / fmt::format("hilstand-labrun-{}-{}", ::getpid(), ++n_);
    // The experiment files of a short real run (and one run into an SQLite file, to compare with).
    const auto local = testing::run_real_campaign(dir_, 60, {5.0}, 20);
    ASSERT_EQ(local.exit_status, 0) << local.log;
    experiment_ = (dir_ / "short-run.toml").string();
    journal_ = (dir_ / "journal.db").string();
    server_.create_database("lab");
    url_ = server_.url("lab");
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  int hilstand(const std::string& args, std::string* out) {
    return run_command(fmt::format("'{}' {}", hilstand_binary(), args), out);
  }
  std::int64_t server_scalar(const std::string& sql) {
    Connection c(url_);
    return c.exec(sql, "reading").int64(0, 0);
  }
  std::int64_t journal_scalar(const std::string& sql) {
    store::Database db(journal_, store::OpenMode::kReadOnly);
    return db.scalar_int(sql, "reading");
  }

  static int n_;
  TestPostgres server_;
  fs::path dir_;
  std::string experiment_, journal_, url_;
};
int RunIntoLabStore::n_ = 0;

TEST_F(RunIntoLabStore, ARunIsJournaledAndForwardedWithEveryRow) {
  std::string out;
  ASSERT_EQ(hilstand(fmt::format("run '{}' --db '{}' --journal '{}' --quiet", experiment_, url_, journal_), &out), 0)
      << out;
  EXPECT_NE(out.find("results: " + url_), std::string::npos) << out;
  EXPECT_EQ(out.find("not every run"), std::string::npos) << out;
  EXPECT_EQ(server_scalar("SELECT COUNT(*) FROM runs WHERE outcome = 'completed'"), 1);
  for (const std::string t : {"samples", "estimates", "predictions", "parasitic_estimates", "events"}) {
    EXPECT_EQ(server_scalar("SELECT COUNT(*) FROM " + t), journal_scalar("SELECT COUNT(*) FROM " + t)) << t;
  }
  EXPECT_GT(server_scalar("SELECT COUNT(*) FROM samples"), 500);
  EXPECT_EQ(journal_scalar("SELECT COUNT(*) FROM forwarding WHERE end_forwarded = 1"), 1);
  // Everything the run read, and the stand's identity, which is known only at its end.
  EXPECT_EQ(server_scalar("SELECT COUNT(*) FROM run_inputs"), journal_scalar("SELECT COUNT(*) FROM run_inputs"));
  EXPECT_GE(server_scalar("SELECT COUNT(*) FROM run_inputs"), 5);  // experiment, profile, flight plan, battery, rig
  Connection c(url_);
  store::Database j(journal_, store::OpenMode::kReadOnly);
  EXPECT_EQ(c.exec("SELECT cycler_serial || '|' || stand_host || '|' || channel FROM runs", "identity").text(0, 0),
            std::get<std::string>(j.scalar("SELECT cycler_serial || '|' || stand_host || '|' || channel FROM runs", "identity")));
  EXPECT_NE(c.exec("SELECT cycler_serial FROM runs", "serial").text(0, 0), "");
}

TEST_F(RunIntoLabStore, ARunWhileTheServerIsDownCompletesAndSyncForwardsItOnce) {
  server_.stop();
  std::string out;
  ASSERT_EQ(hilstand(fmt::format("run '{}' --db '{}' --journal '{}' --quiet --forward-wait 1", experiment_, url_,
                                 journal_),
                     &out),
            0)
      << out;  // the run's outcome does not depend on the server
  EXPECT_NE(out.find("not every run is on"), std::string::npos) << out;
  EXPECT_NE(out.find("hilstand sync --from"), std::string::npos) << out;
  const std::int64_t samples = journal_scalar("SELECT COUNT(*) FROM samples");
  EXPECT_GT(samples, 500);
  EXPECT_EQ(journal_scalar("SELECT COUNT(*) FROM runs WHERE outcome = 'completed'"), 1);

  // The journal says the run is not on the server, and how to put it there.
  ASSERT_EQ(hilstand(fmt::format("runs --db '{}'", journal_), &out), 0) << out;
  EXPECT_NE(out.find("forwarded"), std::string::npos) << out;
  EXPECT_NE(out.find("1 run(s) not yet wholly on"), std::string::npos) << out;

  server_.start();
  ASSERT_EQ(hilstand(fmt::format("sync --from '{}' --to '{}'", journal_, url_), &out), 0) << out;
  EXPECT_EQ(server_scalar("SELECT COUNT(*) FROM samples"), samples);
  ASSERT_EQ(hilstand(fmt::format("runs --db '{}' --format json", journal_), &out), 0) << out;
  EXPECT_NE(out.find(R"("forwarded": "yes")"), std::string::npos) << out;
  EXPECT_EQ(server_scalar("SELECT COUNT(*) FROM runs WHERE outcome = 'completed'"), 1);
  // Again: nothing new.
  ASSERT_EQ(hilstand(fmt::format("sync --from '{}' --to '{}'", journal_, url_), &out), 0) << out;
  EXPECT_NE(out.find("0 rows forwarded"), std::string::npos) << out;
  EXPECT_EQ(server_scalar("SELECT COUNT(*) FROM samples"), samples);
}

TEST_F(RunIntoLabStore, TheNextRunForwardsWhatAnEarlierOneLeftBehind) {
  server_.stop();
  std::string out;
  ASSERT_EQ(hilstand(fmt::format("run '{}' --db '{}' --journal '{}' --quiet --forward-wait 0", experiment_, url_,
                                 journal_),
                     &out),
            0)
      << out;
  server_.start();
  ASSERT_EQ(hilstand(fmt::format("run '{}' --db '{}' --journal '{}' --quiet", experiment_, url_, journal_), &out), 0)
      << out;
  EXPECT_EQ(server_scalar("SELECT COUNT(*) FROM runs WHERE outcome = 'completed'"), 2);
  EXPECT_EQ(server_scalar("SELECT COUNT(*) FROM samples"), journal_scalar("SELECT COUNT(*) FROM samples"));
}

// SLOW (a minute of real time): the server crashes during a real-time run and
// comes back; the run completes on time, and the server ends with every row once.
TEST_F(RunIntoLabStore, AServerCrashDuringARealTimeRunLosesNothing) {
  std::string out;
  int status = -1;
  std::thread run([&] {
    status = hilstand(fmt::format("run '{}' --db '{}' --journal '{}' --quiet --real-time", experiment_, url_, journal_),
                      &out);
  });
  // Until the server has some of the run's samples.
  for (int i = 0; i < 300; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    try {
      if (server_scalar("SELECT COUNT(*) FROM samples") > 50) break;
    } catch (const std::exception&) {
    }
  }
  const std::int64_t before = server_scalar("SELECT COUNT(*) FROM samples");
  server_.kill();
  // The server stays down while the run goes on into its journal: until the
  // journal has 5 s more of samples than when the server went (or 30 s).
  const std::int64_t at_kill = journal_scalar("SELECT COUNT(*) FROM samples");
  std::int64_t while_down = 0;
  for (const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
       while_down < 50 && std::chrono::steady_clock::now() < deadline;) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    while_down = journal_scalar("SELECT COUNT(*) FROM samples") - at_kill;
  }
  server_.start();
  EXPECT_GE(while_down, 50) << "the run did not go on while the server was down";
  run.join();
  ASSERT_EQ(status, 0) << out;
  EXPECT_GT(before, 50);
  EXPECT_EQ(out.find("not every run"), std::string::npos) << out;
  EXPECT_EQ(server_scalar("SELECT COUNT(*) FROM runs WHERE outcome = 'completed'"), 1);
  for (const std::string t : {"samples", "estimates", "predictions", "parasitic_estimates", "events"}) {
    EXPECT_EQ(server_scalar("SELECT COUNT(*) FROM " + t), journal_scalar("SELECT COUNT(*) FROM " + t)) << t;
    EXPECT_EQ(server_scalar(fmt::format("SELECT COUNT(*) - COUNT(DISTINCT source_rowid) FROM {}", t)), 0) << t;
  }
}

TEST_F(RunIntoLabStore, BadArgumentsAreClearErrors) {
  std::string out;
  EXPECT_EQ(hilstand(fmt::format("sync --from '{}' --to results.db", (dir_ / "results.db").string()), &out), 2) << out;
  EXPECT_NE(out.find("expected a PostgreSQL URL"), std::string::npos) << out;
  EXPECT_EQ(hilstand(fmt::format("run '{}' --journal '{}' --db '{}/x.db' --quiet", experiment_, journal_, dir_.string()),
                     &out),
            2)
      << out;
  EXPECT_NE(out.find("--journal is for a run into a lab store"), std::string::npos) << out;
  // A server that refuses the login: the run still completes into its journal.
  EXPECT_EQ(hilstand(fmt::format("sync --from '{}' --to 'postgresql://nobody:pw@127.0.0.1:{}/lab'",
                                 (dir_ / "results.db").string(), server_.port()),
                     &out),
            1)
      << out;
  EXPECT_EQ(out.find(":pw@"), std::string::npos) << out;  // never the password
  EXPECT_NE(out.find("nothing is lost"), std::string::npos) << out;
  // Stopping and watching a run into a lab store go through its journal.
  const std::string url = fmt::format("postgresql://nobody:pw@127.0.0.1:{}/lab", server_.port());
  EXPECT_EQ(hilstand(fmt::format("stop 1 --db '{}'", url), &out), 2) << out;
  EXPECT_NE(out.find("hilstand stop RUN --db JOURNAL"), std::string::npos) << out;
  EXPECT_EQ(out.find(":pw@"), std::string::npos) << out;
  EXPECT_EQ(hilstand(fmt::format("serve --db '{}'", url), &out), 2) << out;
  EXPECT_NE(out.find("serve its journal"), std::string::npos) << out;
  EXPECT_EQ(out.find(":pw@"), std::string::npos) << out;
}

}  // namespace
}  // namespace hilstand::pg
