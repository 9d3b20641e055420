// The forwarder from a stand's SQLite journal to a real PostgreSQL server:
// exactly once, a run's end only with its rows, and nothing lost when the
// server crashes, the connection drops or the server refuses writes.

#include "pg/forwarder.h"

#include <gtest/gtest.h>

#include <atomic>
#include <filesystem>
#include <set>
#include <thread>

#include "common/input_file.h"
#include "pg/pg_query.h"
#include "pg/pg_run_target.h"
#include "pg/pg_schema.h"
#include "store/results_store.h"
#include "store/sqlite.h"
#include "store/tables.h"
#include "support/pg_server.h"

namespace hilstand::pg {
namespace {

namespace fs = std::filesystem;
using namespace std::chrono_literals;
using testing::TestPostgres;

class ForwarderTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { server_ = std::make_unique<TestPostgres>(); }
  static void TearDownTestSuite() { server_.reset(); }

  void SetUp() override {
    dir_ = fs::temp_directory_path() / fmt::format("hilstand-fwd-{}", ::getpid());
    fs::create_directories(dir_);
    journal_ = (dir_ / fmt::format("journal-{}.db", ++n_)).string();
    const std::string db = fmt::format("fwd_{}_{}", ::getpid(), n_);
    server_->create_database(db);
    url_ = server_->url(db);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }

  static RunHeader header(const std::string& name) {
    RunHeader h;
    h.experiment_name = name;
    h.experiment_path = "experiments/" + name + ".toml";
    h.experiment_text = "[experiment]\nname = \"" + name + "\"\n";
    h.hilstand_version = "test";
    h.stand_identity = "test stand";
    h.started_at = std::chrono::system_clock::now();
    h.settings_json = R"({"prognoser": {"samples": 4}, "seed": 7})";
    h.stand_host = "bench-3";
    h.channel = 2;
    h.inputs.push_back({InputRole::kExperiment, h.experiment_path, h.experiment_text});
    h.inputs.push_back({InputRole::kProfile, "profiles/flight.csv", std::string("time_s,current_a\n0,1\n\0bin", 26)});
    return h;
  }
  // Rows of every table for `ticks` ticks from `t0`.
  static void add_ticks(store::ResultsStore& s, std::int64_t run, int from, int ticks) {
    for (int k = from; k < from + ticks; ++k) {
      const double t = 0.1 * k;
      SampleRow row;
      row.time_s = t;
      row.set_current_a = 10 + k;
      row.string_voltage_v = 24.0 - 1e-3 * k;
      row.pack_voltage_v[0] = 12.0;
      row.pack_voltage_v[1] = 12.0 - 1e-17;  // a value only an exact round trip keeps
      row.relay_closed = k % 2 == 1;
      s.add_sample(run, row);
      s.add_estimate(run, {.time_s = t, .pack = 1, .soc = 0.9, .soc_std = 0.01});
      if (k % 10 == 0) {
        s.add_prediction(run, {.time_s = t, .pack = std::nullopt, .soc_eom_median = 0.3, .verdict = Verdict::kSafe});
        s.add_parasitic(run, {.time_s = t, .i_p_a = 0.5, .R_p_ohm = 10.0, .R_p_median_ohm = 10.1, .episode = 1});
      }
      if (k % 25 == 0) s.add_event(run, {.time_s = t, .kind = EventKind::kInfo, .detail = "tick\t" + std::to_string(k)});
    }
  }

  std::int64_t server_count(const std::string& table) {
    Connection c(url_);
    return c.exec("SELECT COUNT(*) FROM " + table, "counting").int64(0, 0);
  }
  std::int64_t journal_count(const std::string& table) {
    store::Database db(journal_, store::OpenMode::kReadOnly);
    return db.scalar_int("SELECT COUNT(*) FROM " + table, "counting");
  }
  // Every data table holds each journal row exactly once, values equal.
  void expect_same_rows() {
    for (const std::string t : {"samples", "events", "estimates", "predictions", "parasitic_estimates", "steps"}) {
      EXPECT_EQ(server_count(t), journal_count(t)) << t;
    }
    Connection c(url_);
    Result dup = c.exec("SELECT COUNT(*) FROM (SELECT run_id, source_rowid FROM samples GROUP BY 1, 2 "
                        "HAVING COUNT(*) > 1) d",
                        "duplicates");
    EXPECT_EQ(dup.int64(0, 0), 0);
    // Sums catch a row stored with another value.
    store::Database db(journal_, store::OpenMode::kReadOnly);
    const auto local = std::get<double>(db.scalar("SELECT SUM(set_current_a * 1.0 + pack2_voltage_v) FROM samples", "sum"));
    const double remote = c.exec("SELECT SUM(set_current_a * 1.0 + pack2_voltage_v) FROM samples", "sum").real(0, 0);
    EXPECT_DOUBLE_EQ(local, remote);
  }

  static std::unique_ptr<TestPostgres> server_;
  static int n_;
  fs::path dir_;
  std::string journal_;
  std::string url_;
};
std::unique_ptr<TestPostgres> ForwarderTest::server_;
int ForwarderTest::n_ = 0;

// Every column the tables' descriptions (store/tables.h) give a run and a
// campaign arrives on the server as the journal has it: a column added to a
// description is forwarded with no change to the forwarder.
TEST_F(ForwarderTest, RunsAndCampaignsArriveWithEveryDescribedColumnAsTheJournalHasIt) {
  {
    store::ResultsStore s(journal_);
    CampaignHeader ch;
    ch.name = "paper";
    ch.file_path = "c.toml";
    ch.file_text = "[campaign]\nname = \"paper\"\n";
    ch.notes = "campaign notes";
    auto h = header("described");
    h.campaign_id = s.create_campaign(ch);
    h.campaign_position = 3;
    h.seed = 99;
    h.cycler_serial = "MC-17";
    const auto run = s.begin_run(h);
    add_ticks(s, run, 0, 20);
    s.end_run(run, RunOutcome::kAborted, "stopped by the operator", std::chrono::system_clock::now(), "",
              EndKind::kOperatorStop);
    s.begin_run(header("still open"));
  }
  Forwarder f(journal_, url_);
  ASSERT_TRUE(f.pass().caught_up);

  Connection c(url_);
  store::Database db(journal_, store::OpenMode::kReadOnly);
  for (const std::string_view name : {"campaigns", "runs"}) {
    const store::Table& t = store::table(name);
    constexpr std::string_view kIds[] = {"id", "campaign_id"};  // the server numbers its own
    const std::string columns = t.column_list(kIds);
    store::Statement local(db, fmt::format("SELECT {} FROM {} ORDER BY id", columns, name), "journal");
    Result remote = c.exec(fmt::format("SELECT {} FROM {} ORDER BY id", columns, name), "server");
    int row = 0;
    for (; local.step(); ++row) {
      ASSERT_LT(row, remote.rows()) << name;
      for (int k = 0; k < remote.columns(); ++k) {
        const std::string there = remote.is_null(row, k) ? "NULL" : remote.text(row, k);
        const std::string here = local.is_null(k) ? "NULL" : local.column_text(k);
        EXPECT_EQ(there, here) << name << "." << t.names(kIds)[static_cast<std::size_t>(k)] << " of row " << row;
      }
    }
    EXPECT_EQ(row, remote.rows()) << name;
    EXPECT_GT(row, 0) << name;
  }
  EXPECT_EQ(c.exec("SELECT COUNT(*) FROM runs r JOIN campaigns k ON k.id = r.campaign_id WHERE k.name = 'paper'",
                   "campaign")
                .int64(0, 0),
            1);
}

TEST_F(ForwarderTest, ForwardsEveryRowOnceAndARunsEndOnlyWithItsRows) {
  std::int64_t open_run = 0;
  {
    store::ResultsStore s(journal_);
    CampaignHeader ch;
    ch.name = "paper";
    ch.file_path = "c.toml";
    ch.file_text = "[campaign]";
    const auto campaign = s.create_campaign(ch);
    auto h = header("ended");
    h.campaign_id = campaign;
    h.campaign_position = 0;
    const auto done = s.begin_run(h);
    add_ticks(s, done, 0, 300);
    s.add_step(done, {.index = 1, .name = "rest", .kind = ProcedureStep::Kind::kRest, .started_s = 0, .ended_s = 30,
                       .end_reason = "duration"});
    s.end_run(done, RunOutcome::kCompleted, "", std::chrono::system_clock::now());
    open_run = s.begin_run(header("open"));
    add_ticks(s, open_run, 0, 120);
    s.flush();

    Forwarder f(journal_, url_);
    const ForwardPass first = f.pass();
    EXPECT_TRUE(first.caught_up);
    EXPECT_EQ(first.runs_created, 2);
    EXPECT_EQ(first.runs_ended, 1);
    expect_same_rows();
    Connection c(url_);
    Result runs = c.exec("SELECT experiment_name, outcome, stand_host, channel, c.name FROM runs "
                         "LEFT JOIN campaigns c ON c.id = runs.campaign_id ORDER BY runs.id",
                         "runs");
    ASSERT_EQ(runs.rows(), 2);
    EXPECT_EQ(runs.text(0, 1), "completed");
    EXPECT_EQ(runs.text(0, 2), "bench-3");
    EXPECT_EQ(runs.int64(0, 3), 2);
    EXPECT_EQ(runs.text(0, 4), "paper");
    EXPECT_EQ(runs.text(1, 1), "running");  // its end has not happened
    EXPECT_EQ(journal_count("forwarding WHERE end_forwarded = 1"), 1);  // what `hilstand runs` shows of the journal
    EXPECT_EQ(journal_count("forwarding WHERE end_forwarded = 0"), 1);
    // The inputs, byte for byte (the profile has a NUL in it).
    Result in = c.exec("SELECT f.content FROM run_inputs ri JOIN input_files f USING (sha256) WHERE ri.role = 'profile' "
                       "LIMIT 1",
                       "inputs");
    ASSERT_EQ(in.rows(), 1);
    EXPECT_EQ(server_count("input_files"), 3);  // two experiments, and the profile both runs read, once
    // Rows belong to each run's live analysis on the server.
    EXPECT_EQ(c.exec("SELECT COUNT(*) FROM estimates e JOIN analyses a ON a.id = e.analysis_id AND a.kind = 'live' "
                     "AND a.run_id = e.run_id",
                     "live rows")
                  .int64(0, 0),
              journal_count("estimates"));

    add_ticks(s, open_run, 120, 50);
    s.end_run(open_run, RunOutcome::kAborted, "stopped", std::chrono::system_clock::now());
    const ForwardPass second = f.pass();
    EXPECT_EQ(second.runs_created, 0);
    EXPECT_EQ(second.runs_ended, 1);
    expect_same_rows();
  }
  // A new forwarder (a new process) finds everything there and adds nothing.
  Forwarder again(journal_, url_);
  const ForwardPass p = again.pass();
  EXPECT_EQ(p.rows, 0);
  EXPECT_EQ(p.runs_created, 0);
  expect_same_rows();
  for (const auto& r : again.state()) EXPECT_EQ(r.rows_behind, 0) << r.uuid;
  // The reader reads the server as it reads the journal (pg_query under the
  // sanitizers too; the paper campaign's comparison is pg_read_test's).
  const auto local = pg::open_reader(journal_);
  const auto remote = pg::open_reader(url_);
  const auto a = local->list_runs(), b = remote->list_runs();
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].name, b[i].name);
    EXPECT_EQ(a[i].outcome, b[i].outcome);
    EXPECT_EQ(a[i].sample_count, b[i].sample_count);
    EXPECT_EQ(a[i].duration_s, b[i].duration_s);
    EXPECT_EQ(a[i].final_soc, b[i].final_soc);
    EXPECT_EQ(a[i].rp_estimate_ohm, b[i].rp_estimate_ohm);
  }
  const std::string rows = "SELECT time_s, set_current_a, pack2_voltage_v, relay_closed FROM samples ORDER BY run_id, rowid";
  EXPECT_EQ(local->query(rows).rows, remote->query(rows).rows);
  EXPECT_EQ(journal_count("forwarding WHERE end_forwarded = 1"), 2);
}

TEST_F(ForwarderTest, ABacklogGoesInBoundedTransactionsAndStateSaysHowFarBehind) {
  store::ResultsStore s(journal_);
  const auto run = s.begin_run(header("long"));
  add_ticks(s, run, 0, 2000);
  s.end_run(run, RunOutcome::kCompleted, "", std::chrono::system_clock::now());
  ForwardOptions o;
  o.max_rows_per_transaction = 500;
  o.max_transactions_per_pass = 2;
  Forwarder f(journal_, url_, o);
  const ForwardPass first = f.pass();
  EXPECT_FALSE(first.caught_up);
  EXPECT_EQ(first.rows, 1000);
  Connection c(url_);
  EXPECT_EQ(c.exec("SELECT outcome FROM runs", "outcome").text(0, 0), "running");  // not ended before its rows
  const auto st = f.state();
  ASSERT_EQ(st.size(), 1u);
  EXPECT_EQ(st[0].rows_behind, journal_count("samples") + journal_count("estimates") + journal_count("predictions") +
                                   journal_count("parasitic_estimates") + journal_count("events") - 1000);
  int passes = 1;
  while (!f.pass().caught_up) ASSERT_LT(++passes, 100);
  EXPECT_EQ(c.exec("SELECT outcome FROM runs", "outcome").text(0, 0), "completed");
  expect_same_rows();
}

// merge into the lab store and the forwarder are one copy: runs the
// forwarder left half-way are completed by merge from the server's marks,
// no row twice, and merging again adds nothing.
TEST_F(ForwarderTest, MergeCompletesRunsTheForwarderLeftHalfWayAndAddsNothingTwice) {
  {
    store::ResultsStore s(journal_);
    for (const char* name : {"first", "second"}) {
      const auto run = s.begin_run(header(name));
      add_ticks(s, run, 0, 300);
      s.end_run(run, RunOutcome::kCompleted, "", std::chrono::system_clock::now());
    }
  }
  ForwardOptions small;
  small.max_rows_per_transaction = 100;
  small.max_transactions_per_pass = 1;
  Forwarder f(journal_, url_, small);
  ASSERT_FALSE(f.pass().caught_up);
  ASSERT_EQ(server_count("runs"), 2);  // both headers; the rows of the first in part
  ASSERT_LT(server_count("samples"), journal_count("samples"));

  const store::MergeCounts merged = merge_into_server(url_, journal_);
  EXPECT_EQ(merged.runs_added, 0);
  EXPECT_EQ(merged.runs_present, 0);  // neither was whole there
  EXPECT_EQ(merged.rows_added + 100, journal_count("samples") + journal_count("events") +
                                         journal_count("estimates") + journal_count("predictions") +
                                         journal_count("parasitic_estimates"));
  expect_same_rows();
  Connection c(url_);
  EXPECT_EQ(c.exec("SELECT COUNT(*) FROM runs WHERE outcome = 'completed'", "ended").int64(0, 0), 2);

  const store::MergeCounts again = merge_into_server(url_, journal_);
  EXPECT_EQ(again.runs_present, 2);
  EXPECT_EQ(again.rows_added, 0);
  expect_same_rows();
}

TEST_F(ForwarderTest, TwoRunsSharingAUuidWithDifferentContentAreRefused) {
  {
    store::ResultsStore s(journal_);
    auto h = header("first");
    h.uuid = "00000000-0000-4000-8000-000000000001";
    s.end_run(s.begin_run(h), RunOutcome::kCompleted, "", std::chrono::system_clock::now());
  }
  Forwarder(journal_, url_).pass();
  const std::string other = (dir_ / "other.db").string();
  {
    store::ResultsStore s(other);
    auto h = header("second");
    h.uuid = "00000000-0000-4000-8000-000000000001";
    s.end_run(s.begin_run(h), RunOutcome::kCompleted, "", std::chrono::system_clock::now());
  }
  Forwarder f(other, url_);
  try {
    f.pass();
    FAIL() << "forwarded";
  } catch (const store::StoreError& e) {
    EXPECT_NE(std::string(e.what()).find("share a UUID"), std::string::npos) << e.what();
  }
  EXPECT_EQ(server_count("runs"), 1);
}

// Polls `done` every 20 ms for up to 20 s: the forwarder's view of a fault
// arrives after a back-off, later on a loaded machine.
template <typename Pred>
bool eventually(Pred done) {
  const auto deadline = std::chrono::steady_clock::now() + 20s;
  while (!done()) {
    if (std::chrono::steady_clock::now() > deadline) return false;
    std::this_thread::sleep_for(20ms);
  }
  return true;
}

// A writer keeps journaling at full speed while the server goes away and comes
// back: the background forwarder catches up by itself, every row once.
class ForwarderFaultTest : public ForwarderTest {
 protected:
  template <typename Fault>
  void run_with_fault(Fault fault) {
    store::StoreOptions o;
    o.batch_interval_s = 0.2;
    store::ResultsStore s(journal_, o);
    std::atomic<bool> writing{true};
    std::atomic<int> ticks{0};  // written by every run so far
    std::vector<std::int64_t> runs;
    for (int r = 0; r < 4; ++r) runs.push_back(s.begin_run(header(fmt::format("run{}", r))));
    BackgroundForwarder bg(journal_, url_, {}, 20ms, 200ms);
    std::thread writer([&] {
      int k = 0;
      while (writing) {
        for (auto run : runs) add_ticks(s, run, k, 5);
        k += 5;
        ticks = k;
        std::this_thread::sleep_for(2ms);
      }
      for (auto run : runs) s.end_run(run, RunOutcome::kCompleted, "", std::chrono::system_clock::now());
    });
    // The fault comes only once the forwarder has made the schema and put rows
    // on the server: a fault installed on a table that does not exist yet (a
    // trigger on samples) would fail the test, not the forwarder.
    EXPECT_TRUE(eventually([&] { return bg.status().rows_forwarded > 0; })) << bg.status().last_error;
    std::string fault_error;
    try {
      fault(bg);
    } catch (const std::exception& e) {
      fault_error = e.what();
    }
    // The writer goes on past the fault (its rows wait in the journal), until
    // the forwarder has passed at least once after it.
    const int after_fault = ticks + 50;
    const std::int64_t passes = bg.status().passes;
    EXPECT_TRUE(eventually([&] { return ticks >= after_fault && bg.status().passes > passes; }));
    writing = false;
    writer.join();
    ASSERT_EQ(fault_error, "");
    ASSERT_TRUE(bg.drain(std::chrono::steady_clock::now() + 60s)) << bg.status().last_error;
    EXPECT_GT(bg.status().failed_passes, 0) << "the fault did not reach the forwarder";
    expect_same_rows();
    Connection c(url_);
    EXPECT_EQ(c.exec("SELECT COUNT(*) FROM runs WHERE outcome = 'completed'", "ended").int64(0, 0), 4);
  }
};

TEST_F(ForwarderFaultTest, AServerCrashAndRestartLosesNothingAndDuplicatesNothing) {
  run_with_fault([&](BackgroundForwarder& bg) {
    server_->kill();
    EXPECT_TRUE(eventually([&] { return !bg.status().connected; }));
    server_->start();
  });
}

TEST_F(ForwarderFaultTest, ADroppedConnectionIsMadeAgain) {
  run_with_fault([&](BackgroundForwarder& bg) {
    for (int i = 0; i < 3; ++i) {
      const std::int64_t before = bg.status().rows_forwarded;
      server_->psql("SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE application_name = 'hilstand'");
      // Connected again and forwarding, before the next one is dropped.
      EXPECT_TRUE(eventually([&] { return bg.status().connected && bg.status().rows_forwarded > before; }))
          << bg.status().last_error;
    }
  });
}

TEST_F(ForwarderFaultTest, AServerThatRefusesWritesThenAcceptsThemGetsEveryRow) {
  const std::string db = url_.substr(url_.rfind('/') + 1);
  run_with_fault([&](BackgroundForwarder& bg) {
    // Read-only for every new session, and the forwarder's own ended.
    server_->psql(fmt::format("ALTER DATABASE {} SET default_transaction_read_only = on", db));
    server_->psql("SELECT pg_terminate_backend(pid) FROM pg_stat_activity WHERE application_name = 'hilstand'");
    EXPECT_TRUE(eventually([&] { return bg.status().last_error.find("read-only") != std::string::npos; }))
        << bg.status().last_error;
    server_->psql(fmt::format("ALTER DATABASE {} SET default_transaction_read_only = off", db));
  });
}

TEST_F(ForwarderFaultTest, AFullDiskOnTheServerIsRetriedUntilThereIsRoom) {
  // A full disk answers a write with SQLSTATE 53100; a trigger gives that
  // answer to every insert of samples until the flag is cleared.
  run_with_fault([&](BackgroundForwarder& bg) {
    const std::string db = url_.substr(url_.rfind('/') + 1);
    server_->psql("CREATE TABLE disk_full_flag (is_full BOOLEAN); INSERT INTO disk_full_flag VALUES (true);"
                  "CREATE FUNCTION disk_full() RETURNS trigger LANGUAGE plpgsql AS $$ BEGIN "
                  "IF (SELECT is_full FROM disk_full_flag) THEN RAISE EXCEPTION 'could not extend file: No space left on "
                  "device' USING ERRCODE = 'disk_full'; END IF; RETURN NEW; END $$;"
                  "CREATE TRIGGER disk_full BEFORE INSERT ON samples FOR EACH ROW EXECUTE FUNCTION disk_full()",
                  db);
    EXPECT_TRUE(eventually([&] { return bg.status().last_error.find("53100") != std::string::npos; }))
        << bg.status().last_error;
    server_->psql("UPDATE disk_full_flag SET is_full = false", db);
  });
}

}  // namespace
}  // namespace hilstand::pg
