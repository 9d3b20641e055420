// hilstand merge's logic (store/merge.h) on real files: two databases merged
// into a third keep every run and row; merging again adds nothing; one UUID
// claimed by two different runs is an error naming the run; a run still
// being written is refused, one whose writer died arrives interrupted.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fmt/format.h>

#include "store/merge.h"
#include "store/results_reader.h"
#include "store/results_store.h"
#include "store/schema.h"
#include "support/temp_dir.h"

namespace hilstand::store {
namespace {

using ::testing::HasSubstr;

const std::chrono::system_clock::time_point kStart{std::chrono::seconds(1'800'000'000)};

std::int64_t count(const std::string& path, const std::string& sql) {
  Database db(path, OpenMode::kReadOnly);
  return db.scalar_int(sql, "counting");
}

RunHeader header(const std::string& name, std::optional<std::int64_t> campaign, std::int64_t position) {
  RunHeader h;
  h.experiment_name = name;
  h.experiment_path = name + ".toml";
  h.experiment_text = "name = '" + name + "'";
  h.hilstand_version = "test";
  h.stand_identity = "sim";
  h.started_at = kStart;
  h.campaign_id = campaign;
  h.campaign_position = position;
  h.stand_host = "bench";
  h.channel = position + 1;
  h.inputs = {{InputRole::kExperiment, h.experiment_path, h.experiment_text},
              {InputRole::kBattery, "pack.toml", "[battery]\nshared = true\n"}};
  return h;
}

// A campaign of two runs with every kind of row, and a re-analysis of the first.
void make_database(const std::string& path, const std::string& prefix) {
  ResultsStore store(path);
  CampaignHeader c;
  c.name = prefix + " campaign";
  c.created_at = kStart;
  const std::int64_t campaign = store.create_campaign(c);
  std::int64_t first = 0;
  for (int k = 0; k < 2; ++k) {
    const std::int64_t run = store.begin_run(header(fmt::format("{}-{}", prefix, k), campaign, k));
    if (k == 0) first = run;
    for (int t = 0; t < 20; ++t) {
      SampleRow s;
      s.time_s = 0.1 * t;
      s.string_voltage_v = 40 - 0.01 * t - k;
      s.pack_voltage_v[0] = 20 - 0.005 * t;
      s.pack_voltage_v[1] = 20 - 0.005 * t;
      store.add_sample(run, s);
      store.add_estimate(run, {0.1 * t, 1, 0.9, 0.01, 20, 0, 1});
      if (t % 10 == 0) {
        PredictionRow p;
        p.time_s = 0.1 * t;
        p.verdict = Verdict::kSafe;
        store.add_prediction(run, p);
      }
      store.add_parasitic(run, {0.1 * t, 0.1, 5, 5, 1});
    }
    store.add_event(run, {0.5, EventKind::kRelaySwitch, "closed 5 ohm"});
    store.add_step(run, {1, "relax", ProcedureStep::Kind::kRest, 0, 1.9, "duration 2 s", 0});
    store.end_run(run, RunOutcome::kCompleted, "profile done", kStart + std::chrono::seconds(2));
  }
  AnalysisHeader a;
  a.run_id = first;
  a.name = "bound20";
  a.hilstand_version = "test";
  a.created_at = kStart;
  AnalysisRows rows;
  rows.estimates.push_back({0.5, 1, 0.8, 0.02, 19.9, 0.01, 0.5});
  rows.events.push_back({1.0, EventKind::kDetection, "found"});
  store.write_analysis(a, rows);
}

// Every row of the run with this UUID, ids left out: equal text, equal rows.
std::string dump_run(const std::string& path, const std::string& uuid) {
  Database db(path, OpenMode::kReadOnly);
  const std::int64_t run =
      db.scalar_int(fmt::format("SELECT id FROM runs WHERE uuid = '{}'", uuid), "finding the run");
  std::string out;
  auto dump = [&](const std::string& sql) {
    Statement s(db, sql, "dumping");
    s.bind(1, run);
    while (s.step()) {
      for (int i = 0; i < s.column_count(); ++i) {
        const std::string name = s.column_name(i);
        if (name == "id" || name == "run_id" || name == "analysis_id" || name == "campaign_id") continue;
        out += format_value(s.column_value(i)) + ",";
      }
      out += "\n";
    }
    out += "--\n";
  };
  dump("SELECT r.*, c.uuid AS campaign_uuid FROM runs r LEFT JOIN campaigns c ON c.id = r.campaign_id "
       "WHERE r.id = ?");
  dump("SELECT * FROM analyses WHERE run_id = ? ORDER BY id");
  for (const char* t : {"samples", "estimates", "predictions", "parasitic_estimates", "events", "steps"}) {
    const bool by_analysis = std::string(t) != "samples" && std::string(t) != "steps";
    dump(by_analysis ? fmt::format("SELECT t.*, a.name FROM {} t LEFT JOIN analyses a ON a.id = t.analysis_id "
                                   "WHERE t.run_id = ? ORDER BY t.rowid",
                                   t)
                     : fmt::format("SELECT * FROM {} WHERE run_id = ? ORDER BY rowid", t));
  }
  // A run's inputs by their key: the order they were written in carries nothing.
  dump("SELECT i.role, i.path, i.sha256, f.size_bytes, f.content FROM run_inputs i JOIN input_files f "
       "ON f.sha256 = i.sha256 WHERE i.run_id = ? ORDER BY i.role, i.path");
  return out;
}

std::vector<std::string> uuids(const std::string& path) {
  Database db(path, OpenMode::kReadOnly);
  Statement s(db, "SELECT uuid FROM runs ORDER BY id", "listing");
  std::vector<std::string> out;
  while (s.step()) out.push_back(s.column_text(0));
  return out;
}

std::string table_counts(const std::string& path) {
  std::string out;
  for (const char* t : {"campaigns", "runs", "analyses", "samples", "estimates", "predictions", "parasitic_estimates",
                        "events", "steps", "run_inputs", "input_files"}) {
    out += fmt::format("{} {}\n", t, count(path, fmt::format("SELECT COUNT(*) FROM {}", t)));
  }
  return out;
}

class MergeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    make_database(a_, "a");
    make_database(b_, "b");
  }
  testing::TempDir dir_;
  std::string a_ = dir_.file("a.db"), b_ = dir_.file("b.db"), lab_ = dir_.file("lab.db");
};

TEST_F(MergeTest, TwoDatabasesMergedKeepEveryRunAndRowAndMergingAgainAddsNothing) {
  {
    ResultsStore lab(lab_);
    const MergeCounts ca = merge_into(lab, a_);
    EXPECT_EQ(ca.runs_added, 2);
    EXPECT_EQ(ca.campaigns_added, 1);
    const MergeCounts cb = merge_into(lab, b_);
    EXPECT_EQ(cb.runs_added, 2);
  }
  EXPECT_EQ(count(lab_, "SELECT COUNT(*) FROM runs"), 4);
  EXPECT_EQ(count(lab_, "SELECT COUNT(*) FROM campaigns"), 2);
  EXPECT_EQ(count(lab_, "SELECT COUNT(*) FROM analyses"), 6);  // a live one per run, a re-analysis per file
  EXPECT_EQ(count(lab_, "SELECT COUNT(*) FROM samples"), 80);
  // The battery file the runs share is stored once across both databases; each experiment once.
  EXPECT_EQ(count(lab_, "SELECT COUNT(*) FROM input_files"), 5);
  for (const std::string& src : {a_, b_}) {
    for (const std::string& uuid : uuids(src)) EXPECT_EQ(dump_run(lab_, uuid), dump_run(src, uuid)) << uuid;
  }
  EXPECT_EQ(count(lab_, "SELECT COUNT(*) FROM pragma_foreign_key_check"), 0);
  // Samples in their order, each run's its own.
  ResultsReader reader(lab_);
  const auto samples = reader.samples(3);
  ASSERT_EQ(samples.size(), 20u);
  for (std::size_t k = 1; k < samples.size(); ++k) EXPECT_GT(samples[k].time_s, samples[k - 1].time_s);

  const std::string before = table_counts(lab_);
  {
    ResultsStore lab(lab_);
    const MergeCounts again = merge_into(lab, a_);
    EXPECT_EQ(again.runs_added, 0);
    EXPECT_EQ(again.runs_present, 2);
    EXPECT_EQ(again.campaigns_present, 1);
    EXPECT_EQ(merge_into(lab, b_).runs_added, 0);
    EXPECT_EQ(merge_into(lab, lab_).runs_added, 0);  // the output into itself
  }
  EXPECT_EQ(table_counts(lab_), before);
}

TEST_F(MergeTest, OneUuidClaimedByTwoDifferentRunsIsAnErrorNamingTheRun) {
  const std::string other = dir_.file("other.db");
  const std::string taken = uuids(a_)[1];
  {
    ResultsStore store(other);
    RunHeader h = header("impostor", std::nullopt, 0);
    h.experiment_text = "something else";
    h.uuid = taken;
    const std::int64_t run = store.begin_run(h);
    store.end_run(run, RunOutcome::kCompleted, "done", kStart);
  }
  ResultsStore lab(lab_);
  merge_into(lab, a_);
  try {
    merge_into(lab, other);
    FAIL() << "a UUID conflict was merged";
  } catch (const StoreError& e) {
    EXPECT_THAT(e.what(), HasSubstr("run 1 'impostor'"));
    EXPECT_THAT(e.what(), HasSubstr(taken));
    EXPECT_THAT(e.what(), HasSubstr("differ"));
  }
  EXPECT_EQ(count(lab_, "SELECT COUNT(*) FROM runs"), 2);
}

TEST_F(MergeTest, ARunStillBeingWrittenIsRefusedAndOneWhoseWriterDiedArrivesInterrupted) {
  const std::string live = dir_.file("live.db");
  {
    ResultsStore writer(live);
    const std::int64_t run = writer.begin_run(header("ongoing", std::nullopt, 0));
    ResultsStore lab(lab_);
    try {
      merge_into(lab, live);
      FAIL() << "a running run was merged";
    } catch (const StoreError& e) {
      EXPECT_THAT(e.what(), HasSubstr(fmt::format("run {} 'ongoing' is still running", run)));
    }
    EXPECT_EQ(count(lab_, "SELECT COUNT(*) FROM runs"), 0);
  }
  // The writer is gone and the run never ended: it is merged as the next writer would mark it.
  ResultsStore lab(lab_);
  EXPECT_EQ(merge_into(lab, live).runs_added, 1);
  EXPECT_EQ(count(lab_, "SELECT COUNT(*) FROM runs WHERE outcome = 'interrupted' AND ended_at_utc IS NULL"), 1);
}

TEST_F(MergeTest, AnOlderSourceIsMigratedAsItIsReadAndItsRunsMerged) {
  const std::string old = dir_.file("v6.db");
  {
    Database v6(old, OpenMode::kReadWriteCreate);
    for (int v = 1; v <= 6; ++v) v6.exec(migration_sql(v), fmt::format("v{} schema", v));
    v6.exec(fmt::format("PRAGMA application_id = {}; PRAGMA user_version = 6;", kApplicationId), "v6 identity");
    v6.exec("INSERT INTO runs (id, experiment_name, experiment_path, experiment_text, experiment_sha256, "
            "hilstand_version, stand_identity, started_at_utc, ended_at_utc, outcome) VALUES "
            "(7, 'old', 'old.toml', 'x', 'abc', '0.6.0', 'sim', '2026-01-01T00:00:00.000Z', "
            "'2026-01-01T00:10:00.000Z', 'completed');"
            "INSERT INTO samples (run_id, time_s, string_voltage_v) VALUES (7, 0.0, 40.0), (7, 0.1, 39.9);",
            "v6 data");
  }
  ResultsStore lab(lab_);
  EXPECT_EQ(merge_into(lab, old).runs_added, 1);
  EXPECT_EQ(count(old, "PRAGMA user_version"), kSchemaVersion);
  EXPECT_EQ(count(lab_, "SELECT COUNT(*) FROM samples"), 2);
  EXPECT_EQ(uuids(lab_), uuids(old));
  EXPECT_EQ(merge_into(lab, old).runs_added, 0);
}

}  // namespace
}  // namespace hilstand::store
