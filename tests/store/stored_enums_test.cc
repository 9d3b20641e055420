// Every value of the enums a run stores as text (records/records.h) goes
// through the schema's CHECK clauses and reads back as itself; text that is
// not one of them is refused on the way in or on the way out.

#include <gtest/gtest.h>

#include <chrono>
#include <set>

#include "records/records.h"
#include "store/results_reader.h"
#include "store/results_store.h"
#include "support/run_header.h"
#include "support/temp_dir.h"

namespace hilstand::store {
namespace {

TEST(StoredEnums, EveryOutcomeAndEventKindIsStoredAndReadBackAsItself) {
  testing::TempDir dir;
  const std::string db = dir.file("results.db");
  std::vector<std::pair<std::int64_t, RunOutcome>> runs;
  {
    ResultsStore store(db);
    for (RunOutcome o : all_outcomes()) {
      const std::int64_t id = store.begin_run(testing::test_run_header(std::string(to_string(o))));
      for (EventKind k : all_event_kinds()) store.add_event(id, {0.5, k, std::string(to_string(k))});
      if (o != RunOutcome::kRunning) store.end_run(id, o, "reason", std::chrono::system_clock::now());
      runs.push_back({id, o});
    }
  }
  ASSERT_EQ(runs.size(), 6u);
  ResultsReader reader(db);
  std::set<std::string> texts;
  for (const auto& [id, o] : runs) {
    EXPECT_EQ(reader.run(id).outcome, o) << to_string(o);
    texts.insert(std::string(to_string(o)));
    const auto events = reader.events(id, reader.find_analysis(id, "").id);
    ASSERT_EQ(events.size(), all_event_kinds().size());
    for (std::size_t k = 0; k < events.size(); ++k) {
      EXPECT_EQ(events[k].kind, all_event_kinds()[k]);
      EXPECT_EQ(events[k].detail, to_string(all_event_kinds()[k]));
    }
  }
  EXPECT_EQ(texts.size(), runs.size()) << "two outcomes share a text";
  for (RunOutcome o : all_outcomes()) EXPECT_EQ(parse_outcome(to_string(o)), o);
  for (EventKind k : all_event_kinds()) EXPECT_EQ(parse_event_kind(to_string(k)), k);
  EXPECT_FALSE(parse_outcome("finished"));
  EXPECT_FALSE(parse_event_kind("warning"));
}

}  // namespace
}  // namespace hilstand::store
