// The shared writer for many concurrent runs, on real SQLite files: every row
// of every run committed exactly once and in order, a writer killed by SIGKILL
// losing under 1 s of any run, one run's failure leaving the others alone, a
// store-wide failure reaching every run, and readers reading while it writes.

#include "store/store_writer.h"

#include <signal.h>
#include <sys/mman.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <thread>

#include "store/results_reader.h"
#include "support/temp_dir.h"

namespace hilstand::store {
namespace {

using ::testing::HasSubstr;

const std::chrono::system_clock::time_point kStart{std::chrono::seconds(1'800'000'000)};

RunHeader header(int i) {
  RunHeader h;
  h.experiment_name = fmt::format("channel-{}", i);
  h.experiment_path = "experiments/channel.toml";
  h.experiment_text = "[experiment]\n";
  h.hilstand_version = "0.1.0";
  h.stand_identity = fmt::format("hilstand-sim channel {}", i);
  h.started_at = kStart;
  return h;
}

SampleRow sample(int tick) {
  SampleRow s;
  s.time_s = tick * 0.1;
  s.set_current_a = 20;
  s.cycler_current_a = 19.9;
  s.battery_current_a = 19.9;
  s.string_voltage_v = 40 - 0.001 * tick;
  s.pack_voltage_v[0] = 20 - 0.0005 * tick;
  s.pack_voltage_v[1] = 20 - 0.0005 * tick;
  return s;
}

EstimateRow estimate(int tick, int pack) {
  EstimateRow e;
  e.time_s = tick * 0.1;
  e.pack = pack;
  e.soc = 1.0 - 0.0001 * tick;
  return e;
}

// What a run's loop hands over at one tick: a sample, two pack estimates, a
// prediction every 10 ticks and an event (committed at once) every 50.
void write_tick(StoreWriter& w, std::int64_t run, int tick) {
  w.add_sample(run, sample(tick));
  w.add_estimate(run, estimate(tick, 1));
  w.add_estimate(run, estimate(tick, 2));
  if (tick % 10 == 0) {
    PredictionRow p;
    p.time_s = tick * 0.1;
    p.verdict = Verdict::kSafe;
    w.add_prediction(run, p);
  }
  if (tick % 50 == 49) w.add_event(run, {tick * 0.1, EventKind::kInfo, fmt::format("tick {}", tick)});
}

std::int64_t scalar(Database& db, const std::string& sql) { return db.scalar_int(sql, "checking"); }

class StoreWriterTest : public ::testing::Test {
 protected:
  testing::TempDir dir;
  std::string db_path = dir.file("results.db");
};

TEST_F(StoreWriterTest, SixtyFourRunsFromEightThreadsEndWithEveryRowOnceInRunOrder) {
  constexpr int kRuns = 64, kThreads = 8, kTicks = 300;
  std::vector<std::int64_t> ids;
  {
    StoreWriter writer(db_path);
    for (int i = 0; i < kRuns; ++i) ids.push_back(writer.begin_run(header(i)));
    std::vector<std::thread> threads;
    std::atomic<int> failures{0};
    for (int t = 0; t < kThreads; ++t) {
      threads.emplace_back([&, t] {
        try {
          // Each thread drives its runs tick by tick, as an I/O thread drives its channels.
          for (int tick = 0; tick < kTicks; ++tick) {
            for (int i = t; i < kRuns; i += kThreads) write_tick(writer, ids[i], tick);
          }
          for (int i = t; i < kRuns; i += kThreads) {
            writer.end_run(ids[i], RunOutcome::kCompleted, "profile done", kStart + std::chrono::minutes(1));
          }
        } catch (const std::exception& e) {
          ADD_FAILURE() << e.what();
          ++failures;
        }
      });
    }
    for (auto& th : threads) th.join();
    ASSERT_EQ(failures.load(), 0);
    const WriterStats stats = writer.stats();
    EXPECT_EQ(stats.failed_commits, 0);
    EXPECT_EQ(stats.runs_failed, 0);
    EXPECT_GT(stats.commits, 0);
  }
  Database db(db_path, OpenMode::kReadOnly);
  EXPECT_EQ(scalar(db, "SELECT COUNT(*) FROM runs WHERE outcome = 'completed'"), kRuns);
  EXPECT_EQ(scalar(db, "SELECT COUNT(*) FROM samples"), kRuns * kTicks);
  EXPECT_EQ(scalar(db, "SELECT COUNT(*) FROM estimates"), kRuns * kTicks * 2);
  EXPECT_EQ(scalar(db, "SELECT COUNT(*) FROM predictions"), kRuns * kTicks / 10);
  EXPECT_EQ(scalar(db, "SELECT COUNT(*) FROM events"), kRuns * kTicks / 50);
  // Exactly once: no (run, time) twice.
  EXPECT_EQ(scalar(db, "SELECT COUNT(*) FROM (SELECT run_id, time_s FROM samples GROUP BY run_id, time_s "
                       "HAVING COUNT(*) > 1)"),
            0);
  // In run order: within each run, rowids follow time.
  EXPECT_EQ(scalar(db, "SELECT COUNT(*) FROM (SELECT time_s, LAG(time_s) OVER (PARTITION BY run_id ORDER BY rowid) "
                       "AS before FROM samples) WHERE before >= time_s"),
            0);
  EXPECT_EQ(scalar(db, "SELECT COUNT(*) FROM (SELECT time_s, pack, LAG(time_s) OVER (PARTITION BY run_id, pack "
                       "ORDER BY rowid) AS before FROM estimates) WHERE before >= time_s"),
            0);
  // Estimates belong to their run's live analysis.
  EXPECT_EQ(scalar(db, "SELECT COUNT(*) FROM estimates e JOIN analyses a ON a.id = e.analysis_id "
                       "WHERE a.run_id = e.run_id AND a.kind = 'live'"),
            kRuns * kTicks * 2);
}

// An event is committed when add_event returns, with the rows queued before it.
TEST_F(StoreWriterTest, AnEventIsDurableOnReturnWithTheRowsBeforeIt) {
  StoreWriter writer(db_path);
  const std::int64_t run = writer.begin_run(header(1));
  for (int tick = 0; tick < 3; ++tick) writer.add_sample(run, sample(tick));
  writer.add_event(run, {0.2, EventKind::kRelaySwitch, "closed 10 ohm"});
  Database db(db_path, OpenMode::kReadOnly);
  EXPECT_EQ(scalar(db, "SELECT COUNT(*) FROM samples"), 3);
  EXPECT_EQ(scalar(db, "SELECT COUNT(*) FROM events WHERE kind = 'relay_switch'"), 1);
  writer.add_sample(run, sample(3));
  writer.flush(run);
  EXPECT_EQ(scalar(db, "SELECT COUNT(*) FROM samples"), 4);
}

// A posted event (a loop serving many runs) returns at once, is committed
// at once all the same, and flush() waits for it.
TEST_F(StoreWriterTest, APostedEventCommitsWithoutTheCallerWaitingAndFlushWaitsForIt) {
  WriterOptions options;
  options.max_batch_wait = std::chrono::milliseconds(60000);  // rows alone would wait a minute
  StoreWriter writer(db_path, options);
  const std::int64_t run = writer.begin_run(header(1));
  writer.add_sample(run, sample(0));
  writer.post_event(run, {0.0, EventKind::kRelaySwitch, "10 ohm connected"});
  StepRow step;
  step.name = "rest";
  step.kind = ProcedureStep::Kind::kRest;
  writer.post_step(run, step);
  Database db(db_path, OpenMode::kReadOnly);
  // Urgent: committed within moments, not with the minute's batch.
  for (int i = 0; i < 500 && scalar(db, "SELECT COUNT(*) FROM events WHERE kind = 'relay_switch'") == 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  EXPECT_EQ(scalar(db, "SELECT COUNT(*) FROM events WHERE kind = 'relay_switch'"), 1);
  EXPECT_EQ(scalar(db, "SELECT COUNT(*) FROM samples"), 1);  // with the rows before it
  writer.add_sample(run, sample(1));
  writer.post_event(run, {0.1, EventKind::kInfo, "second"});
  writer.flush(run);
  EXPECT_EQ(scalar(db, "SELECT COUNT(*) FROM events WHERE detail = 'second'"), 1);
  EXPECT_EQ(scalar(db, "SELECT COUNT(*) FROM steps"), 1);
}

// The writer killed mid-write with many runs going: each run loses under 1 s
// of samples, the file opens, and every run is marked interrupted.
TEST_F(StoreWriterTest, AKilledWriterLosesUnderOneSecondOfEveryRunAndTheFileOpens) {
  constexpr int kRuns = 32, kThreads = 4;
  // The last tick each run handed over, seen by the parent after the kill.
  auto* handed = static_cast<std::atomic<int>*>(
      ::mmap(nullptr, sizeof(std::atomic<int>) * kRuns, PROT_READ | PROT_WRITE, MAP_SHARED | MAP_ANONYMOUS, -1, 0));
  ASSERT_NE(handed, MAP_FAILED);
  for (int i = 0; i < kRuns; ++i) new (&handed[i]) std::atomic<int>(-1);
  int ready[2];
  ASSERT_EQ(::pipe(ready), 0);
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    try {
      StoreWriter writer(db_path);
      std::vector<std::int64_t> ids;
      for (int i = 0; i < kRuns; ++i) ids.push_back(writer.begin_run(header(i)));
      std::vector<std::thread> threads;
      for (int t = 0; t < kThreads; ++t) {
        threads.emplace_back([&, t] {
          for (int tick = 0;; ++tick) {  // virtual time, as fast as the writer lets it go
            for (int i = t; i < kRuns; i += kThreads) {
              handed[i].store(tick);
              write_tick(writer, ids[i], tick);
            }
            if (tick == 100 && t == 0) {
              const char go = 1;
              if (::write(ready[1], &go, 1) != 1) ::_exit(3);
            }
          }
        });
      }
      for (auto& th : threads) th.join();
    } catch (...) {
    }
    ::_exit(2);
  }
  ::close(ready[1]);
  char go = 0;
  ASSERT_EQ(::read(ready[0], &go, 1), 1);
  {
    // Well into the writing: the kill comes once every run has rows committed
    // (a batch or more written), seen through a connection of our own.
    Database db(db_path, OpenMode::kReadOnly);
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
    while (scalar(db, "SELECT COUNT(DISTINCT run_id) FROM samples") < kRuns &&
           std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(2));
    }
    ASSERT_EQ(scalar(db, "SELECT COUNT(DISTINCT run_id) FROM samples"), kRuns) << "no batch was committed";
  }
  ::kill(child, SIGKILL);
  int status = 0;
  ::waitpid(child, &status, 0);
  ASSERT_TRUE(WIFSIGNALED(status));
  ::close(ready[0]);

  {
    ResultsReader reader(db_path);
    const auto runs = reader.list_runs();
    ASSERT_EQ(runs.size(), static_cast<std::size_t>(kRuns));
    for (const auto& r : runs) EXPECT_EQ(r.outcome, RunOutcome::kInterrupted);
  }
  ResultsStore store(db_path);
  EXPECT_EQ(store.open_report().interrupted_runs.size(), static_cast<std::size_t>(kRuns));
  EXPECT_EQ(store.open_report().quick_check, "ok");
  Database db(db_path, OpenMode::kReadOnly);
  for (int i = 0; i < kRuns; ++i) {
    const std::int64_t run = store.open_report().interrupted_runs[static_cast<std::size_t>(i)];
    const std::int64_t count = scalar(db, fmt::format("SELECT COUNT(*) FROM samples WHERE run_id = {}", run));
    const std::int64_t last = scalar(
        db, fmt::format("SELECT COALESCE(CAST(ROUND(MAX(time_s) * 10) AS INTEGER), -1) FROM samples WHERE run_id = {}",
                        run));
    EXPECT_EQ(count, last + 1) << "run " << run << ": samples missing before its last committed one";
    const int lost_ticks = handed[i].load() - static_cast<int>(last);
    EXPECT_GE(lost_ticks, 0);
    EXPECT_LT(lost_ticks, 10) << "run " << run << " lost " << lost_ticks * 0.1 << " s of samples";
  }
  ::munmap(handed, sizeof(std::atomic<int>) * kRuns);
}

// A run whose rows break a constraint (a sample without a time) fails alone:
// its later calls throw, its end is still written as failed, and the other
// runs' rows in the same transactions all commit.
TEST_F(StoreWriterTest, OneRunsBadRowsFailThatRunAloneAndItsEndIsStillWritten) {
  StoreWriter writer(db_path);
  const std::int64_t bad = writer.begin_run(header(1));
  const std::int64_t good = writer.begin_run(header(2));
  for (int tick = 0; tick < 20; ++tick) {
    write_tick(writer, good, tick);
    if (tick < 5) writer.add_sample(bad, sample(tick));
  }
  SampleRow no_time = sample(5);
  no_time.time_s = kNoValue;
  writer.add_sample(bad, no_time);
  try {
    writer.flush(bad);
    FAIL() << "the bad run's flush returned";
  } catch (const StoreError& e) {
    EXPECT_THAT(e.what(), HasSubstr(db_path));
    EXPECT_THAT(e.what(), HasSubstr("NOT NULL"));
  }
  EXPECT_THROW(writer.add_sample(bad, sample(6)), StoreError);
  for (int tick = 20; tick < 40; ++tick) write_tick(writer, good, tick);
  writer.end_run(good, RunOutcome::kCompleted, "profile done", kStart);
  EXPECT_THROW(writer.end_run(bad, RunOutcome::kCompleted, "profile done", kStart), StoreError);
  EXPECT_EQ(writer.stats().runs_failed, 1);

  Database db(db_path, OpenMode::kReadOnly);
  EXPECT_EQ(scalar(db, fmt::format("SELECT COUNT(*) FROM samples WHERE run_id = {}", good)), 40);
  EXPECT_EQ(scalar(db, fmt::format("SELECT COUNT(*) FROM estimates WHERE run_id = {}", good)), 80);
  EXPECT_EQ(scalar(db, fmt::format("SELECT COUNT(*) FROM runs WHERE id = {} AND outcome = 'completed'", good)), 1);
  // The bad run: never completed, and not left open either.
  EXPECT_EQ(scalar(db, fmt::format("SELECT COUNT(*) FROM runs WHERE id = {} AND outcome = 'failed' AND reason LIKE "
                                   "'%rows were lost%'",
                                   bad)),
            1);
}

// A run whose queue fills (the writer held up by another connection's write
// lock) fails alone; the other run keeps every row.
TEST_F(StoreWriterTest, ARunWhoseQueueFillsFailsAloneAndTheOtherKeepsItsRows) {
  WriterOptions options;
  options.max_queue_rows = 50;
  StoreWriter writer(db_path, options);
  const std::int64_t flood = writer.begin_run(header(1));
  const std::int64_t steady = writer.begin_run(header(2));
  {
    Database blocker(db_path, OpenMode::kReadWrite);
    Transaction hold(blocker, "holding the write lock");
    blocker.exec("INSERT INTO campaigns (name, created_at_utc) VALUES ('held', 'now')", "holding");
    // Rows at one instant: no back-pressure, only the queue bound.
    bool flood_failed = false;
    for (int i = 0; i < 100 && !flood_failed; ++i) {
      SampleRow s = sample(0);
      s.time_s = 0.001 * i;
      try {
        writer.add_sample(flood, s);
      } catch (const StoreError& e) {
        EXPECT_THAT(e.what(), HasSubstr("rows of this run wait for the writer"));
        flood_failed = true;
      }
    }
    EXPECT_TRUE(flood_failed);
    for (int i = 0; i < 20; ++i) {
      SampleRow s = sample(0);
      s.time_s = 0.001 * i;
      writer.add_sample(steady, s);
    }
  }  // the blocker rolls back: the writer goes on
  writer.flush(steady);
  EXPECT_THROW(writer.flush(flood), StoreError);
  writer.end_run(steady, RunOutcome::kCompleted, "profile done", kStart);
  Database db(db_path, OpenMode::kReadOnly);
  EXPECT_EQ(scalar(db, fmt::format("SELECT COUNT(*) FROM samples WHERE run_id = {}", steady)), 20);
}

// A store that cannot grow fails every run: each one's next call throws, so
// each runner stops its stand, and none is reported complete.
TEST_F(StoreWriterTest, AFullStoreFailsEveryRun) {
  WriterOptions options;
  options.store.max_size_bytes = 256 * 1024;
  StoreWriter writer(db_path, options);
  std::vector<std::int64_t> ids;
  for (int i = 0; i < 4; ++i) ids.push_back(writer.begin_run(header(i)));
  std::vector<bool> failed(ids.size(), false);
  for (int tick = 0; tick < 100000 && std::find(failed.begin(), failed.end(), false) != failed.end(); ++tick) {
    for (std::size_t i = 0; i < ids.size(); ++i) {
      if (failed[i]) continue;
      try {
        write_tick(writer, ids[i], tick);
      } catch (const StoreError& e) {
        EXPECT_THAT(e.what(), HasSubstr("full"));
        failed[i] = true;
      }
    }
  }
  for (std::size_t i = 0; i < ids.size(); ++i) {
    EXPECT_TRUE(failed[i]) << "run " << ids[i];
    EXPECT_THROW(writer.flush(ids[i]), StoreError);
  }
  EXPECT_GE(writer.stats().failed_commits, 1);
}

// Readers on other connections (as `hilstand runs`, `query` in another
// process) read consistent data while many runs write: every committed event
// comes with every sample before it, and no run has a gap in its samples.
TEST_F(StoreWriterTest, ReadersSeeConsistentDataWhileManyRunsWrite) {
  constexpr int kRuns = 16, kTicks = 400;
  StoreWriter writer(db_path);
  std::vector<std::int64_t> ids;
  for (int i = 0; i < kRuns; ++i) ids.push_back(writer.begin_run(header(i)));
  std::atomic<bool> done{false};
  std::atomic<int> reads{0};
  std::thread reader([&] {
    Database db(db_path, OpenMode::kReadOnly);
    while (!done.load()) {
      // One read transaction: a snapshot.
      db.exec("BEGIN", "reading");
      const std::int64_t gaps = scalar(
          db, "SELECT COUNT(*) FROM (SELECT run_id, COUNT(*) AS n, MAX(ROUND(time_s * 10)) AS last FROM samples "
              "GROUP BY run_id) WHERE n != last + 1");
      const std::int64_t events_ahead = scalar(
          db, "SELECT COUNT(*) FROM events e WHERE e.time_s > (SELECT MAX(s.time_s) FROM samples s "
              "WHERE s.run_id = e.run_id) + 1e-9");
      db.exec("COMMIT", "reading");
      EXPECT_EQ(gaps, 0);
      EXPECT_EQ(events_ahead, 0);
      ResultsReader runs(db_path);  // what `hilstand runs` does
      EXPECT_EQ(runs.list_runs().size(), static_cast<std::size_t>(kRuns));
      ++reads;
    }
  });
  for (int tick = 0; tick < kTicks; ++tick) {
    for (const std::int64_t run : ids) write_tick(writer, run, tick);
  }
  for (const std::int64_t run : ids) writer.end_run(run, RunOutcome::kCompleted, "profile done", kStart);
  done = true;
  reader.join();
  EXPECT_GT(reads.load(), 0);
  Database db(db_path, OpenMode::kReadOnly);
  EXPECT_EQ(scalar(db, "SELECT COUNT(*) FROM samples"), kRuns * kTicks);
}

}  // namespace
}  // namespace hilstand::store
