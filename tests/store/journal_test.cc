// A stand's journal as the forwarder to the lab store reads it (journal.h),
// on real files written through ResultsStore: the runs and their ends, each
// run's header, campaign, inputs, analyses and steps, its rows after a rowid
// with their values as stored, one snapshot across many reads, and the
// `forwarding` notes.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <cmath>
#include <stdexcept>

#include "store/journal.h"
#include "store/results_store.h"
#include "store/schema.h"
#include "support/temp_dir.h"

namespace hilstand::store {
namespace {

using ::testing::ElementsAre;
using ::testing::Pair;

const std::chrono::system_clock::time_point kStart{std::chrono::seconds(1'800'000'000)};

RunHeader header(const std::string& name) {
  RunHeader h;
  h.experiment_name = name;
  h.experiment_path = "experiments/" + name + ".toml";
  h.experiment_text = "[experiment]\nname = \"" + name + "\"\n";
  h.hilstand_version = "0.1.0";
  h.stand_identity = "sim";
  h.started_at = kStart;
  h.stand_host = "bench3";
  h.channel = 2;
  return h;
}

SampleRow sample(double t) {
  SampleRow s;
  s.time_s = t;
  s.set_current_a = 10;
  s.pack_voltage_v[0] = 20 - t;
  s.pack_voltage_v[1] = 21 - t;
  s.relay_closed = t > 0.15;
  return s;
}

double real(const Value& v) { return std::get<double>(v); }

class JournalTest : public ::testing::Test {
 protected:
  // The columns of the journal's table, in the table's order, but run_id.
  std::vector<std::string> stored_columns(std::string_view table) {
    Database db(path, OpenMode::kReadOnly);
    Statement s(db, fmt::format("SELECT name FROM pragma_table_info('{}') ORDER BY cid", table), "test");
    std::vector<std::string> out;
    while (s.step()) {
      if (s.column_text(0) != "run_id") out.push_back(s.column_text(0));
    }
    return out;
  }

  testing::TempDir dir{"journal-test"};
  std::string path = dir.file("journal.db");
};

TEST_F(JournalTest, TheRowTablesNameEveryColumnOfTheirTableButRunIdInTheTablesOrder) {
  { ResultsStore s(path); }
  for (const ExportTable t : kRowTables) {
    const RowTable& spec = row_table(t);
    const std::vector<std::string> described(spec.columns.begin(), spec.columns.end());
    EXPECT_EQ(described, stored_columns(spec.name)) << spec.name;
    if (t == ExportTable::kSamples) {
      EXPECT_EQ(spec.analysis_column, -1);
    } else {
      ASSERT_GE(spec.analysis_column, 0) << spec.name;
      EXPECT_EQ(spec.columns[static_cast<std::size_t>(spec.analysis_column)], "analysis_id") << spec.name;
    }
  }
  EXPECT_THROW(row_table(ExportTable::kSteps), std::invalid_argument);
}

TEST_F(JournalTest, OpeningAnOlderFileReadsItsVersionAndMigratesNothing) {
  {
    Database db(path, OpenMode::kReadWriteCreate);
    for (int v = 1; v <= 6; ++v) db.exec(migration_sql(v), "building a version 6 file");
    db.exec(fmt::format("PRAGMA application_id = {}; PRAGMA user_version = 6", kApplicationId), "test");
  }
  EXPECT_EQ(Journal(path).schema_version(), 6);
  Database db(path, OpenMode::kReadOnly);
  EXPECT_EQ(db.scalar_int("PRAGMA user_version", "test"), 6);
  EXPECT_THROW(Journal(dir.file("missing.db")), StoreError);
}

TEST_F(JournalTest, RowsComeAfterTheMarkInRowidOrderAtMostTheLimitWithTheirValuesAsStored) {
  std::int64_t a = 0, b = 0, live = 0;
  {
    ResultsStore s(path);
    a = s.begin_run(header("a"));
    b = s.begin_run(header("b"));
    live = *s.live_analysis_id(a);
    for (int k = 0; k < 5; ++k) {
      s.add_sample(a, sample(0.1 * k));
      s.add_sample(b, sample(0.1 * k));  // interleaved: a's rowids are not consecutive
    }
    s.add_prediction(a, {.time_s = 0.4, .pack = std::nullopt, .soc_eom_median = 0.3, .verdict = Verdict::kUnsafe});
    s.add_event(a, {0.2, EventKind::kDetection, "load found"});
    s.add_event(a, {0.3, EventKind::kInfo, "tab\there"});
    s.end_run(a, RunOutcome::kCompleted, "done", kStart + std::chrono::seconds(1));
    s.end_run(b, RunOutcome::kCompleted, "done", kStart + std::chrono::seconds(1));
  }
  Journal j(path);
  EXPECT_EQ(j.schema_version(), kSchemaVersion);
  std::vector<JournalRow> rows;
  const auto keep = [&](const JournalRow& r) { rows.push_back(r); };

  EXPECT_EQ(j.read_rows_after(ExportTable::kSamples, a, 0, 3, keep), 3);
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_LT(rows[0].rowid, rows[1].rowid);
  EXPECT_LT(rows[1].rowid, rows[2].rowid);
  const JournalRow& first = rows[0];
  ASSERT_EQ(first.values.size(), row_table(ExportTable::kSamples).columns.size());
  EXPECT_EQ(real(first.values[0]), 0.0);                              // time_s
  EXPECT_EQ(real(first.values[5]), 20.0);                             // pack1_voltage_v
  EXPECT_EQ(std::get<std::int64_t>(first.values[7]), 0);              // relay_closed, an integer
  EXPECT_TRUE(std::holds_alternative<std::monostate>(first.values[2]));  // cycler_current_a: NULL
  EXPECT_TRUE(std::holds_alternative<std::monostate>(first.values[9]));  // pack3_voltage_v: NULL
  EXPECT_FALSE(first.analysis_id);

  EXPECT_EQ(j.count_rows_after(ExportTable::kSamples, a, 0), 5);
  EXPECT_EQ(j.count_rows_after(ExportTable::kSamples, a, rows[2].rowid), 2);
  const std::int64_t mark = rows[2].rowid;
  rows.clear();
  EXPECT_EQ(j.read_rows_after(ExportTable::kSamples, a, mark, 100, keep), 2);
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_GT(rows[0].rowid, mark);
  EXPECT_EQ(std::get<std::int64_t>(rows[1].values[7]), 1);  // t = 0.4: relay closed
  EXPECT_EQ(j.read_rows_after(ExportTable::kSamples, a, rows[1].rowid, 100, keep), 0);

  rows.clear();
  EXPECT_EQ(j.read_rows_after(ExportTable::kPredictions, a, 0, 100, keep), 1);
  EXPECT_TRUE(std::holds_alternative<std::monostate>(rows[0].values[1]));  // the string's row: no pack
  EXPECT_EQ(std::get<std::string>(rows[0].values[8]), "unsafe");
  EXPECT_EQ(rows[0].analysis_id, live);
  EXPECT_EQ(std::get<std::int64_t>(rows[0].values[10]), live);

  rows.clear();
  EXPECT_EQ(j.read_rows_after(ExportTable::kEvents, a, 0, 100, keep), 2);
  EXPECT_EQ(std::get<std::string>(rows[0].values[1]), "detection");
  EXPECT_EQ(rows[0].analysis_id, live);  // a detection is the live analysis's
  EXPECT_EQ(std::get<std::string>(rows[1].values[2]), "tab\there");
  EXPECT_FALSE(rows[1].analysis_id);  // the run's own
  EXPECT_EQ(j.count_rows_after(ExportTable::kEvents, b, 0), 0);
  EXPECT_THROW(j.read_rows_after(ExportTable::kSteps, a, 0, 1, keep), std::invalid_argument);
}

TEST_F(JournalTest, AReadWhoseCallbackThrowsLeavesTheNextReadWhole) {
  std::int64_t run = 0;
  {
    ResultsStore s(path);
    run = s.begin_run(header("r"));
    for (int k = 0; k < 4; ++k) s.add_sample(run, sample(0.1 * k));
    s.flush();
  }
  Journal j(path);
  EXPECT_THROW(j.read_rows_after(ExportTable::kSamples, run, 0, 10,
                                 [](const JournalRow&) { throw std::runtime_error("the server refused it"); }),
               std::runtime_error);
  std::int64_t seen = 0;
  EXPECT_EQ(j.read_rows_after(ExportTable::kSamples, run, 0, 10, [&](const JournalRow&) { ++seen; }), 4);
  EXPECT_EQ(seen, 4);
}

TEST_F(JournalTest, ASnapshotSeesNothingCommittedAfterItsFirstRead) {
  ResultsStore s(path);
  const std::int64_t run = s.begin_run(header("live"));
  for (int k = 0; k < 3; ++k) s.add_sample(run, sample(0.1 * k));
  s.flush();
  Journal j(path);
  {
    const ReadTransaction snapshot = j.snapshot();
    EXPECT_EQ(j.count_rows_after(ExportTable::kSamples, run, 0), 3);
    for (int k = 3; k < 5; ++k) s.add_sample(run, sample(0.1 * k));
    s.end_run(run, RunOutcome::kAborted, "stopped", kStart + std::chrono::seconds(1));
    // The rows and the end committed meanwhile are not in this snapshot.
    EXPECT_EQ(j.count_rows_after(ExportTable::kSamples, run, 0), 3);
    EXPECT_EQ(j.runs().at(0).outcome, RunOutcome::kRunning);
  }
  EXPECT_EQ(j.count_rows_after(ExportTable::kSamples, run, 0), 5);
  EXPECT_EQ(j.runs().at(0).outcome, RunOutcome::kAborted);
}

TEST_F(JournalTest, RunsGiveEachRunsEndAndOnlyTheWantedOnes) {
  std::int64_t done = 0, open = 0;
  std::string done_uuid;
  {
    ResultsStore s(path);
    auto h = header("done");
    h.uuid = "00000000-0000-4000-8000-00000000000d";
    done = s.begin_run(h);
    s.end_run(done, RunOutcome::kUnsafeStop, "relay stuck", kStart + std::chrono::seconds(5), "SN-42");
    open = s.begin_run(header("open"));
    s.flush();
  }
  Journal j(path);
  const std::vector<JournalRun> runs = j.runs();
  ASSERT_EQ(runs.size(), 2u);
  EXPECT_EQ(runs[0].id, done);
  EXPECT_EQ(runs[0].uuid, "00000000-0000-4000-8000-00000000000d");
  EXPECT_EQ(runs[0].outcome, RunOutcome::kUnsafeStop);
  EXPECT_EQ(runs[0].reason, "relay stuck");
  EXPECT_EQ(runs[0].ended_at_utc, format_utc(kStart + std::chrono::seconds(5)));
  EXPECT_EQ(runs[0].cycler_serial, "SN-42");
  EXPECT_EQ(runs[1].id, open);
  EXPECT_EQ(runs[1].outcome, RunOutcome::kRunning);
  EXPECT_FALSE(runs[1].ended_at_utc);
  EXPECT_EQ(runs[1].uuid.size(), 36u);  // made by the store

  const std::vector<JournalRun> wanted = j.runs([&](std::int64_t id) { return id != done; });
  ASSERT_EQ(wanted.size(), 1u);
  EXPECT_EQ(wanted[0].id, open);
}

TEST_F(JournalTest, ARunsHeaderCampaignInputsAnalysesAndStepsAreItsRows) {
  std::int64_t campaign = 0, run = 0, again = 0;
  const std::string bytes("profile\0\xff\n", 10);
  {
    ResultsStore s(path);
    campaign = s.create_campaign({"paper", "c.toml", "[campaign]", kStart, "first try", ""});
    auto h = header("stepped");
    h.campaign_id = campaign;
    h.campaign_position = 0;
    h.seed = 11;
    h.inputs = {{InputRole::kProfile, "profiles/p.csv", bytes}, {InputRole::kExperiment, "e.toml", "text"}};
    run = s.begin_run(h);
    s.add_step(run, {.index = 1, .name = "rest", .kind = ProcedureStep::Kind::kRest, .started_s = 0, .ended_s = 30,
                     .end_reason = "duration"});
    s.add_step(run, {.index = 2, .name = "pulse", .kind = ProcedureStep::Kind::kCurrent, .started_s = 30,
                     .ended_s = 40.5, .end_reason = "run ended: aborted", .charge_c = kNoValue});
    s.end_run(run, RunOutcome::kAborted, "operator", kStart + std::chrono::seconds(40));
    AnalysisHeader a;
    a.run_id = run;
    a.name = "again";
    a.hilstand_version = "0.2.0";
    a.created_at = kStart + std::chrono::seconds(60);
    a.notes = "other R_p prior";
    again = s.write_analysis(a, {});
  }
  Journal j(path);
  const std::optional<RunsRow> r = j.run(run);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->experiment_name, "stepped");
  EXPECT_EQ(r->campaign_id, campaign);
  EXPECT_EQ(r->campaign_position, 0);
  EXPECT_EQ(r->seed, 11);
  EXPECT_EQ(r->stand_host, "bench3");
  EXPECT_EQ(r->channel, 2);
  EXPECT_EQ(r->uuid.size(), 36u);
  EXPECT_EQ(r->started_at_utc, format_utc(kStart));
  EXPECT_FALSE(j.run(run + 100));

  const std::optional<CampaignRecord> c = j.campaign(campaign);
  ASSERT_TRUE(c);
  EXPECT_EQ(c->name, "paper");
  EXPECT_EQ(c->file_path, "c.toml");
  EXPECT_EQ(c->file_text, "[campaign]");
  EXPECT_EQ(c->file_sha256.size(), 64u);
  EXPECT_EQ(c->created_at_utc, format_utc(kStart));
  EXPECT_EQ(c->notes, "first try");
  EXPECT_EQ(c->uuid.size(), 36u);
  EXPECT_EQ(c->run_ids, std::vector<std::int64_t>{run});
  EXPECT_FALSE(j.campaign(campaign + 100));

  const std::vector<StoredInput> inputs = j.inputs(run);  // by role, then path
  ASSERT_EQ(inputs.size(), 2u);
  EXPECT_EQ(inputs[0].file.role, InputRole::kExperiment);
  EXPECT_EQ(inputs[1].file.role, InputRole::kProfile);
  EXPECT_EQ(inputs[1].file.path, "profiles/p.csv");
  EXPECT_EQ(inputs[1].file.content, bytes);  // every byte, the NUL too
  EXPECT_EQ(inputs[1].sha256.size(), 64u);

  const std::vector<AnalysisRecord> analyses = j.analyses(run);
  ASSERT_EQ(analyses.size(), 2u);
  EXPECT_EQ(analyses[0].kind, AnalysisKind::kLive);
  EXPECT_EQ(analyses[1].id, again);
  EXPECT_EQ(analyses[1].name, "again");
  EXPECT_EQ(analyses[1].kind, AnalysisKind::kReprocess);
  EXPECT_EQ(analyses[1].hilstand_version, "0.2.0");
  EXPECT_EQ(analyses[1].created_at_utc, format_utc(kStart + std::chrono::seconds(60)));
  EXPECT_EQ(analyses[1].notes, "other R_p prior");

  EXPECT_EQ(j.steps_after(run, 0).size(), 2u);
  const std::vector<StepRow> later = j.steps_after(run, 1);
  ASSERT_EQ(later.size(), 1u);
  EXPECT_EQ(later[0].index, 2);
  EXPECT_EQ(later[0].name, "pulse");
  EXPECT_EQ(later[0].kind, ProcedureStep::Kind::kCurrent);
  EXPECT_EQ(later[0].ended_s, 40.5);
  EXPECT_EQ(later[0].end_reason, "run ended: aborted");
  EXPECT_TRUE(std::isnan(later[0].charge_c));  // none recorded: NULL in the file
  EXPECT_TRUE(j.steps_after(run, 2).empty());
}

TEST_F(JournalTest, EveryRunIsNotedOnceAndThenHowFarItWasForwarded) {
  std::int64_t first = 0, second = 0, third = 0;
  {
    ResultsStore s(path);
    first = s.begin_run(header("first"));
    second = s.begin_run(header("second"));
  }
  Journal j(path);
  EXPECT_TRUE(j.forwarding().empty());
  EXPECT_EQ(j.note_new_runs("postgresql://labdb/hilstand", kStart), 2);
  EXPECT_EQ(j.note_new_runs("postgresql://labdb/hilstand", kStart), 0);
  j.note_forwarded(first, "postgresql://labdb/hilstand", true, kStart + std::chrono::seconds(1));
  {
    ResultsStore s(path);
    third = s.begin_run(header("third"));
  }
  // A new run is noted; the notes already there stay as they are.
  EXPECT_EQ(j.note_new_runs("postgresql://other/hilstand", kStart), 1);
  const auto notes = j.forwarding();
  EXPECT_THAT(notes, ElementsAre(Pair(first, ::testing::_), Pair(second, ::testing::_), Pair(third, ::testing::_)));
  EXPECT_EQ(notes.at(first).target, "postgresql://labdb/hilstand");
  EXPECT_TRUE(notes.at(first).end_forwarded);
  EXPECT_FALSE(notes.at(second).end_forwarded);
  EXPECT_EQ(notes.at(third).target, "postgresql://other/hilstand");
  EXPECT_FALSE(notes.at(third).end_forwarded);
  Database db(path, OpenMode::kReadOnly);
  EXPECT_EQ(std::get<std::string>(db.scalar(fmt::format("SELECT updated_at_utc FROM forwarding WHERE run_id = {}", first),
                                            "test")),
            format_utc(kStart + std::chrono::seconds(1)));
}

}  // namespace
}  // namespace hilstand::store
