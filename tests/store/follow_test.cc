// Reading rows by rowid, as the live view follows runs while they are written.

#include <gtest/gtest.h>

#include <chrono>

#include "store/results_reader.h"
#include "store/results_store.h"
#include "support/temp_dir.h"

namespace hilstand::store {
namespace {

RunHeader header(const std::string& name) {
  RunHeader h;
  h.experiment_name = name;
  h.experiment_path = name + ".toml";
  h.hilstand_version = "test";
  h.stand_identity = "test";
  h.started_at = std::chrono::system_clock::now();
  h.profile_end_s = 42.5;
  return h;
}

SampleRow sample(double t) {
  SampleRow s;
  s.time_s = t;
  s.pack_voltage_v[0] = 20;
  s.pack_voltage_v[1] = 19;
  return s;
}

TEST(FollowRows, EachRowIsReadOnceAcrossRunsAndOtherAnalysesAreLeftOut) {
  testing::TempDir dir;
  ResultsStore store(dir.file("r.db"));
  const auto a = store.begin_run(header("a"));
  const auto b = store.begin_run(header("b"));
  store.add_sample(a, sample(0.1));
  store.add_sample(b, sample(0.1));
  store.add_estimate(a, {0.1, 1, 0.99, 0.01});
  store.add_event(a, {0.1, EventKind::kRelaySwitch, "closed 5 ohm"});
  {
    ResultsReader reader(dir.file("r.db"));
    RowMarks marks;
    auto rows = reader.rows_after(marks, 100);
    ASSERT_EQ(rows.samples.size(), 2u);
    EXPECT_EQ(rows.samples[0].run_id, a);
    EXPECT_EQ(rows.samples[1].run_id, b);
    EXPECT_EQ(rows.samples[1].row.pack_voltage_v[1], 19);
    ASSERT_EQ(rows.estimates.size(), 1u);
    ASSERT_EQ(rows.events.size(), 1u);
    EXPECT_EQ(rows.events[0].row.kind, EventKind::kRelaySwitch);
    EXPECT_FALSE(rows.more);
    // Nothing new: nothing read.
    const RowMarks before = marks;
    EXPECT_TRUE(reader.rows_after(marks, 100).samples.empty());
    EXPECT_EQ(marks.samples, before.samples);
    // New rows only, a limited number at a time.
    for (int k = 2; k <= 6; ++k) store.add_sample(a, sample(0.1 * k));
    store.add_prediction(a, {0.5, std::nullopt, 0.1, 0.2, 0.3, 1, 2, 3, Verdict::kUnsafe, 0.25});
    store.flush();
    rows = reader.rows_after(marks, 3);
    EXPECT_TRUE(rows.more);
    ASSERT_EQ(rows.samples.size(), 3u);
    EXPECT_DOUBLE_EQ(rows.samples[0].row.time_s, 0.2);
    ASSERT_EQ(rows.predictions.size(), 1u);
    EXPECT_EQ(rows.predictions[0].row.verdict, Verdict::kUnsafe);
    rows = reader.rows_after(marks, 3);
    ASSERT_EQ(rows.samples.size(), 2u);
    EXPECT_DOUBLE_EQ(rows.samples[1].row.time_s, 0.6);
    // One run up to the marks: what a follower starting now has not read.
    const auto upto = reader.run_rows_upto(a, marks);
    EXPECT_EQ(upto.samples.size(), 6u);
    EXPECT_EQ(upto.predictions.size(), 1u);
    EXPECT_EQ(reader.run_rows_upto(a, RowMarks{}).samples.size(), 0u);
    const auto statuses = reader.run_statuses();
    ASSERT_EQ(statuses.size(), 2u);
    EXPECT_EQ(statuses[0].outcome, RunOutcome::kRunning);
    EXPECT_DOUBLE_EQ(statuses[0].profile_end_s, 42.5);
    EXPECT_EQ(reader.last_marks().samples, marks.samples);
  }
  // A re-analysis's rows are not the live view's.
  store.end_run(a, RunOutcome::kCompleted, "done", std::chrono::system_clock::now());
  AnalysisHeader h;
  h.run_id = a;
  h.name = "again";
  h.created_at = std::chrono::system_clock::now();
  AnalysisRows more;
  more.estimates.push_back({0.1, 1, 0.5, 0.01});
  more.predictions.push_back({0.5, std::nullopt, 0.1, 0.2, 0.3, 1, 2, 3, Verdict::kSafe, 0.9});
  more.events.push_back({0.3, EventKind::kDetection, "again"});
  store.write_analysis(h, more);
  ResultsReader reader(dir.file("r.db"));
  RowMarks marks;
  const auto rows = reader.rows_after(marks, 100);
  EXPECT_EQ(rows.estimates.size(), 1u);
  EXPECT_EQ(rows.predictions.size(), 1u);
  for (const auto& e : rows.events) EXPECT_NE(e.row.detail, "again");
  EXPECT_EQ(reader.run_rows_upto(a, marks).estimates.size(), 1u);
}

}  // namespace
}  // namespace hilstand::store
