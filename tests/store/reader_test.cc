// The read side: run summaries, exports, and a query connection that cannot
// write and works while a run is writing.

#include "store/results_reader.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include <atomic>
#include <filesystem>
#include <sstream>
#include <thread>

#include "common/error.h"
#include "store/results_store.h"
#include "store/schema.h"
#include "support/temp_dir.h"

namespace hilstand::store {
namespace {

using ::testing::HasSubstr;

const std::chrono::system_clock::time_point kStart{std::chrono::seconds(1'800'000'000)};

RunHeader header(const std::string& name) {
  RunHeader h;
  h.experiment_name = name;
  h.experiment_path = name + ".toml";
  h.experiment_text = "text of " + name;
  h.hilstand_version = "0.1.0";
  h.stand_identity = "sim";
  h.started_at = kStart;
  return h;
}

// A run of 3 s with two packs, an unsafe verdict from 2.0 s, a detection, and
// parasitic estimates converging on 10 ohm.
std::int64_t write_run(ResultsStore& store, std::optional<std::int64_t> campaign = std::nullopt) {
  RunHeader h = header("paper-rp10");
  h.campaign_id = campaign;
  h.campaign_position = 0;
  const std::int64_t run = store.begin_run(h);
  for (int i = 0; i <= 30; ++i) {
    const double t = i * 0.1;
    SampleRow s;
    s.time_s = t;
    s.set_current_a = 20;
    s.pack_voltage_v[0] = 20.0 - t;
    s.pack_voltage_v[1] = 20.1 - t;
    s.relay_closed = t >= 1.0;
    s.parasitic_resistance_ohm = t >= 1.0 ? 10.0 : kNoValue;
    store.add_sample(run, s);
    store.add_estimate(run, {t, 1, 0.9 - 0.01 * i, 0.01, 20.0 - t, 0.001, 0.5});
    store.add_estimate(run, {t, 2, 0.92 - 0.01 * i, 0.01, 20.1 - t, 0.001, 0.5});
    if (i % 10 == 0) {
      PredictionRow p;
      p.time_s = t;
      p.soc_eom_min = 0.1;
      p.soc_eom_median = 0.2;
      p.soc_eom_max = 0.3;
      p.verdict = t >= 2.0 ? Verdict::kUnsafe : Verdict::kSafe;
      p.probability_complete = t >= 2.0 ? 0.1 : 0.99;
      store.add_prediction(run, p);
    }
    if (t >= 1.0) store.add_parasitic(run, {t, 2.0, 10.0 + (3.0 - t), 10.0 + 0.1 * (3.0 - t)});
  }
  store.add_event(run, {1.0, EventKind::kRelaySwitch, "closed 10 ohm"});
  store.add_event(run, {1.5, EventKind::kDetection, "i_p 2.0 A"});
  store.end_run(run, RunOutcome::kCompleted, "profile done", kStart + std::chrono::seconds(3));
  return run;
}

class ReaderTest : public ::testing::Test {
 protected:
  testing::TempDir dir;
  std::string db_path = dir.file("results.db");
};

TEST_F(ReaderTest, RunSummaryAnswersTheCommonQuestions) {
  std::int64_t campaign = 0, run = 0;
  {
    ResultsStore store(db_path);
    campaign = store.create_campaign({"paper", "paper-campaign.toml", "x", kStart, "", ""});
    run = write_run(store, campaign);
  }
  ResultsReader reader(db_path);
  const auto runs = reader.list_runs();
  ASSERT_EQ(runs.size(), 1u);
  const RunSummary& s = runs[0];
  EXPECT_EQ(s.id, run);
  EXPECT_EQ(s.campaign_id, campaign);
  EXPECT_EQ(s.name, "paper-rp10");
  EXPECT_EQ(s.outcome, RunOutcome::kCompleted);
  EXPECT_EQ(s.reason, "profile done");
  EXPECT_DOUBLE_EQ(*s.duration_s, 3.0);
  EXPECT_EQ(s.sample_count, 31);
  EXPECT_NEAR(*s.final_soc, 0.6, 1e-12);  // the lower of the two packs at the last estimate
  EXPECT_DOUBLE_EQ(*s.first_unsafe_time_s, 2.0);
  EXPECT_DOUBLE_EQ(*s.first_detection_time_s, 1.5);
  EXPECT_FALSE(s.cutoff_time_s.has_value());
  EXPECT_NEAR(*s.rp_estimate_ohm, 10.0, 1e-12);  // the last median, not the last instantaneous value
}

TEST_F(ReaderTest, ShowRunGivesHeaderCountsAndEvents) {
  std::int64_t run = 0;
  {
    ResultsStore store(db_path);
    run = write_run(store);
  }
  ResultsReader reader(db_path);
  EXPECT_FALSE(reader.show_run(run + 1).has_value());
  const auto d = reader.show_run(run);
  ASSERT_TRUE(d.has_value());
  EXPECT_EQ(d->experiment_path, "paper-rp10.toml");
  EXPECT_EQ(d->experiment_sha256.size(), 64u);
  EXPECT_EQ(d->estimate_count, 62);
  EXPECT_EQ(d->prediction_count, 4);
  EXPECT_EQ(d->parasitic_count, 21);
  ASSERT_EQ(d->events.rows.size(), 2u);
  EXPECT_EQ(std::get<std::string>(d->events.rows[1][1]), "detection");
}

TEST_F(ReaderTest, ExportWritesCsvAndJsonInTimeOrder) {
  std::int64_t run = 0;
  {
    ResultsStore store(db_path);
    run = write_run(store);
  }
  ResultsReader reader(db_path);
  const QueryResult samples = reader.export_table(run, ExportTable::kSamples);
  ASSERT_EQ(samples.rows.size(), 31u);
  std::ostringstream csv;
  write_csv(samples, csv);
  const std::string text = csv.str();
  EXPECT_EQ(text.substr(0, text.find('\n')),
            "time_s,set_current_a,cycler_current_a,battery_current_a,string_voltage_v,pack1_voltage_v,"
            "pack2_voltage_v,relay_closed,parasitic_resistance_ohm");
  EXPECT_THAT(text, HasSubstr("\n0,20,,,,20,20.1,0,\n"));  // NULLs are empty fields
  EXPECT_THAT(text, HasSubstr("\n1,20,,,,19,19.1,1,10\n"));
  std::ostringstream json;
  write_json(reader.export_table(run, ExportTable::kPredictions), json);
  const auto parsed = nlohmann::json::parse(json.str());
  ASSERT_EQ(parsed.size(), 4u);
  EXPECT_EQ(parsed[3]["verdict"], "unsafe");
  EXPECT_TRUE(parsed[0]["pack"].is_null());
  EXPECT_TRUE(reader.export_table(run + 5, ExportTable::kEvents).rows.empty());
}

// Each estimate's episode (a load that comes and goes is two), as the table stores it.
TEST_F(ReaderTest, ParasiticExportCarriesTheEpisodeOfEachEstimate) {
  std::int64_t run = 0;
  {
    ResultsStore store(db_path);
    run = store.begin_run(header("two-loads"));
    store.add_parasitic(run, {1.0, 2.0, 10.0, 10.0, 1});
    store.add_parasitic(run, {1.1, 2.0, 10.2, 10.1, 1});
    store.add_parasitic(run, {5.0, 4.0, 5.0, 5.0, 2});
    store.end_run(run, RunOutcome::kCompleted, "profile done", kStart + std::chrono::seconds(6));
  }
  ResultsReader reader(db_path);
  std::ostringstream csv;
  write_csv(reader.export_table(run, ExportTable::kParasitic), csv);
  EXPECT_EQ(csv.str(), "time_s,i_p_a,R_p_ohm,R_p_median_ohm,episode\n1,2,10,10,1\n1.1,2,10.2,10.1,1\n5,4,5,5,2\n");
}

// Whose runs a store holds (a lab store holds many stands'): each run's host,
// stand and channel, and the runs of one host, one stand or since a time.
TEST_F(ReaderTest, RunsSayWhoseTheyAreAndAreFilteredByHostStandAndStart) {
  struct Stand {
    const char* host;
    const char* identity;
    const char* serial;
    std::int64_t channel;
    int day;
  };
  const Stand stands[] = {{"bench-1", "cycler tcp://192.168.1.20:57570, relays serial:///dev/ttyUSB0", "MC-17", 1, 0},
                          {"bench-1", "cycler tcp://192.168.1.20:57570, relays serial:///dev/ttyUSB0", "MC-17", 2, 1},
                          {"bench-2", "hilstand-sim rig.toml (lab)", "HILSTAND-SIM", 1, 2}};
  {
    ResultsStore store(db_path);
    for (const Stand& st : stands) {
      RunHeader h = header(st.host);
      h.stand_host = st.host;
      h.stand_identity = st.identity;
      h.channel = st.channel;
      h.started_at = kStart + std::chrono::hours(24 * st.day);
      const std::int64_t run = store.begin_run(h);
      store.end_run(run, RunOutcome::kCompleted, "done", h.started_at + std::chrono::seconds(1), st.serial);
    }
  }
  ResultsReader reader(db_path);
  const std::vector<RunSummary> all = reader.list_runs();
  ASSERT_EQ(all.size(), 3u);
  EXPECT_EQ(all[1].stand_host, "bench-1");
  EXPECT_EQ(all[1].cycler_serial, "MC-17");
  EXPECT_EQ(all[1].channel, 2);
  EXPECT_EQ(all[2].stand_identity, "hilstand-sim rig.toml (lab)");
  EXPECT_EQ(all[2].uuid.size(), 36u);

  auto ids = [&](const RunFilter& f) {
    std::vector<std::int64_t> out;
    for (const RunSummary& r : reader.list_runs(f)) out.push_back(r.id);
    return out;
  };
  EXPECT_EQ(ids({.host = "bench-1"}), (std::vector<std::int64_t>{1, 2}));
  EXPECT_EQ(ids({.stand = "MC-17"}), (std::vector<std::int64_t>{1, 2}));
  EXPECT_EQ(ids({.stand = "192.168.1.20"}), (std::vector<std::int64_t>{1, 2}));
  EXPECT_EQ(ids({.stand = "HILSTAND-SIM"}), (std::vector<std::int64_t>{3}));
  // kStart is 2027-01-15T08:00:00Z: the second run started a day later.
  EXPECT_EQ(ids({.since = "2027-01-16"}), (std::vector<std::int64_t>{2, 3}));
  EXPECT_EQ(ids({.since = "2027-01-16T08:00:00.001Z"}), (std::vector<std::int64_t>{3}));
  EXPECT_EQ(ids({.host = "bench-1", .since = "2027-01-16"}), (std::vector<std::int64_t>{2}));
  EXPECT_TRUE(ids({.host = "bench-9"}).empty());
  try {
    reader.list_runs({.since = "yesterday"});
    FAIL() << "--since yesterday was taken";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("--since 'yesterday': give a date (2026-12-01)"));
  }
}

// A table cuts long text to keep a terminal readable, and says so and how to see it whole.
TEST(TableOutput, ACutValueIsMarkedAndTheTableSaysHowToSeeItWhole) {
  const std::string reason(80, 'r');
  QueryResult r;
  r.columns = {"kind", "detail"};
  r.rows = {{std::string("error"), reason}, {std::string("info"), std::string("short")}};
  std::ostringstream out;
  write_table(r, out);
  EXPECT_THAT(out.str(), HasSubstr(std::string(57, 'r') + "...\n"));
  EXPECT_THAT(out.str(), ::testing::EndsWith(
                             "(1 value(s) cut at 60 characters, ending \"...\": --format csv or --format json shows "
                             "them whole)\n"));
  r.rows.pop_back();
  r.rows[0][1] = std::string("fits");
  std::ostringstream whole;
  write_table(r, whole);
  EXPECT_THAT(whole.str(), ::testing::Not(HasSubstr("cut at")));
}

TEST_F(ReaderTest, QueryRefusesEveryKindOfWriteAndChangesNothing) {
  {
    ResultsStore store(db_path);
    write_run(store);
  }
  ResultsReader reader(db_path);
  for (const char* sql : {"INSERT INTO events (run_id, time_s, kind) VALUES (1, 0, 'x')",
                          "UPDATE runs SET outcome = 'failed'", "DELETE FROM samples", "DROP TABLE samples",
                          "CREATE TABLE mine (x)", "PRAGMA user_version = 9", "PRAGMA query_only = 0",
                          "PRAGMA journal_mode = DELETE", "ATTACH DATABASE ':memory:' AS other",
                          "WITH d AS (SELECT 1) DELETE FROM samples", "VACUUM", "SELECT 1; DELETE FROM samples"}) {
    SCOPED_TRACE(sql);
    EXPECT_THROW(reader.query(sql), StoreError);
  }
  // After all of that, the connection still cannot write and the data is whole.
  EXPECT_THROW(reader.query("DELETE FROM samples"), StoreError);
  const QueryResult r = reader.query(
      "SELECT (SELECT COUNT(*) FROM samples), (SELECT outcome FROM runs), (SELECT COUNT(*) FROM events)");
  EXPECT_EQ(std::get<std::int64_t>(r.rows[0][0]), 31);
  EXPECT_EQ(std::get<std::string>(r.rows[0][1]), "completed");
  EXPECT_EQ(std::get<std::int64_t>(r.rows[0][2]), 2);
  // Pragmas are refused even to read (WriterLockTest.PragmasAreRefusedWhateverTheirCaseOrForm).
  Database check(db_path, OpenMode::kReadOnly);
  EXPECT_EQ(check.scalar_int("PRAGMA user_version", "version"), kSchemaVersion);
}

TEST_F(ReaderTest, QueryErrorsSayWhatWentWrong) {
  {
    ResultsStore store(db_path);
  }
  ResultsReader reader(db_path);
  try {
    reader.query("UPDATE runs SET reason = ''");
    FAIL();
  } catch (const StoreError& e) {
    EXPECT_THAT(e.what(), HasSubstr("only reads"));
  }
  try {
    reader.query("SELECT nonsense FROM runs");
    FAIL();
  } catch (const StoreError& e) {
    EXPECT_THAT(e.what(), HasSubstr("no such column"));
  }
}

TEST_F(ReaderTest, MissingDatabaseIsNotCreated) {
  EXPECT_THROW(ResultsReader reader(db_path), StoreError);
  EXPECT_FALSE(std::filesystem::exists(db_path));
}

TEST_F(ReaderTest, ReaderIsNotBlockedByAnOpenWriteTransaction) {
  ResultsStore store(db_path);
  const std::int64_t run = store.begin_run(header("live"));
  for (int i = 0; i <= 10; ++i) store.add_sample(run, {.time_s = i * 0.1});  // one committed batch
  ResultsReader reader(db_path);
  // Another connection holds the write lock with uncommitted rows.
  Database writer(db_path, OpenMode::kReadWrite);
  Transaction tx(writer, "holding the write lock");
  writer.exec("INSERT INTO samples (run_id, time_s) VALUES (1, 99)", "uncommitted insert");
  const QueryResult r = reader.query("SELECT COUNT(*) FROM samples");
  EXPECT_EQ(std::get<std::int64_t>(r.rows[0][0]), 11);  // sees the committed rows only
  const auto runs = reader.list_runs();
  ASSERT_EQ(runs.size(), 1u);
  EXPECT_EQ(runs[0].outcome, RunOutcome::kRunning);  // the writer is alive
}

TEST_F(ReaderTest, QueriesWorkWhileARunIsWriting) {
  ResultsStore store(db_path);
  const std::int64_t run = store.begin_run(header("live"));
  store.flush();
  ResultsReader reader(db_path);
  std::atomic<bool> done{false};
  std::thread writer([&] {
    for (int i = 0; i < 1000; ++i) store.add_sample(run, {.time_s = i * 0.1});  // 100 batch commits
    store.end_run(run, RunOutcome::kCompleted, "profile done", kStart);
    done = true;
  });
  std::int64_t last = 0;
  int queries = 0;
  bool decreased = false;
  while (!done || queries == 0) {
    const QueryResult r = reader.query("SELECT COUNT(*) FROM samples");
    const std::int64_t n = std::get<std::int64_t>(r.rows[0][0]);
    decreased = decreased || n < last;
    last = n;
    ++queries;
  }
  writer.join();
  EXPECT_FALSE(decreased);
  EXPECT_GT(queries, 1);
  EXPECT_EQ(std::get<std::int64_t>(reader.query("SELECT COUNT(*) FROM samples").rows[0][0]), 1000);
}

}  // namespace
}  // namespace hilstand::store
