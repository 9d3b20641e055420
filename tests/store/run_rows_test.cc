// The reader's typed reads of one run (results_reader_rows.cc), which the
// report and reprocess use: the rows in their defined order, and stored text
// parsed into the enums, an unknown text being an error that says where it is.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fmt/format.h>

#include <cmath>

#include "common/error.h"
#include "store/results_reader.h"
#include "store/results_store.h"
#include "support/temp_dir.h"

namespace hilstand::store {
namespace {

using ::testing::HasSubstr;

const std::chrono::system_clock::time_point kStart{std::chrono::seconds(1'800'000'000)};

RunHeader header(const std::string& name, std::optional<std::int64_t> campaign, std::int64_t position) {
  RunHeader h;
  h.experiment_name = name;
  h.experiment_path = "experiments/" + name + ".toml";
  h.experiment_text = "text of " + name;
  h.hilstand_version = "0.1.0";
  h.stand_identity = "sim";
  h.started_at = kStart;
  h.campaign_id = campaign;
  h.campaign_position = position;
  h.settings_json = R"({"seed": 7})";
  h.seed = 7;
  return h;
}

PredictionRow prediction(double t, std::optional<int> pack, double soc_median, Verdict verdict) {
  PredictionRow p;
  p.time_s = t;
  p.pack = pack;
  p.soc_eom_min = soc_median - 0.1;
  p.soc_eom_median = soc_median;
  p.soc_eom_max = soc_median + 0.1;
  p.eod_time_median_s = 100 + t;
  p.verdict = verdict;
  p.probability_complete = 0.5;
  return p;
}

class RunRowsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ResultsStore store(db_path);
    campaign = store.create_campaign({"rows campaign", "c.toml", "text", kStart, "", ""});
    // Written out of campaign order: the reader gives them in position order.
    second = store.begin_run(header("second", campaign, 1));
    store.end_run(second, RunOutcome::kAborted, "operator", kStart + std::chrono::seconds(1));
    run = store.begin_run(header("first", campaign, 0));
    // Samples written out of time order, two of them at the same time.
    for (double t : {0.2, 0.0, 0.1}) {
      SampleRow s;
      s.time_s = t;
      s.cycler_current_a = 10 + t;
      s.pack_voltage_v[0] = 20 - t;
      s.relay_closed = t > 0.15;
      store.add_sample(run, s);
    }
    SampleRow tie;
    tie.time_s = 0.1;
    tie.cycler_current_a = 99;
    tie.battery_current_a = 98;
    store.add_sample(run, tie);
    // Estimates: pack 2 first, times reversed.
    for (int pack : {2, 1}) {
      for (double t : {0.2, 0.1, 0.0}) store.add_estimate(run, {t, pack, 0.9 - t, 0.01, 20.0, 0.0, 0.5});
    }
    store.add_prediction(run, prediction(1.0, 2, 0.4, Verdict::kUnsafe));
    store.add_prediction(run, prediction(1.0, std::nullopt, 0.3, Verdict::kUncertain));
    store.add_prediction(run, prediction(0.5, 1, 0.6, Verdict::kSafe));
    store.add_parasitic(run, {0.2, 2.0, 10.0, 10.1, 1});
    store.add_parasitic(run, {0.1, 1.9, 11.0, 11.0, 0});
    store.add_event(run, {0.2, EventKind::kCutoff, "pack 1 at 17 V"});
    store.add_event(run, {0.1, EventKind::kRelaySwitch, "closed 10 ohm"});
    store.add_event(run, {0.15, EventKind::kDetection, "live detection"});
    store.end_run(run, RunOutcome::kCompleted, "profile done", kStart + std::chrono::seconds(2));
    AnalysisHeader a;
    a.run_id = run;
    a.name = "again";
    a.hilstand_version = "0.1.0";
    a.created_at = kStart + std::chrono::seconds(3);
    AnalysisRows rows;
    rows.predictions.push_back(prediction(0.5, std::nullopt, 0.7, Verdict::kSafe));
    rows.events.push_back({0.12, EventKind::kDetection, "reanalysis detection"});
    reanalysis = store.write_analysis(a, rows);
  }

  // Changes one stored value as another program might (the reader refuses to write).
  void tamper(const std::string& sql) {
    Database db(db_path, OpenMode::kReadWrite);
    db.exec(sql, "tampering for the test");
  }

  testing::TempDir dir;
  std::string db_path = dir.file("results.db");
  std::int64_t campaign = 0, run = 0, second = 0, reanalysis = 0;
};

TEST_F(RunRowsTest, TheRunRowComesWithItsCampaignAndItsOutcomeParsed) {
  ResultsReader reader(db_path);
  const RunsRow r = reader.run(run);
  EXPECT_EQ(r.id, run);
  EXPECT_EQ(r.experiment_name, "first");
  EXPECT_EQ(r.experiment_path, "experiments/first.toml");
  EXPECT_EQ(r.experiment_text, "text of first");
  EXPECT_EQ(r.experiment_sha256.size(), 64u);
  EXPECT_EQ(r.campaign_id, campaign);
  EXPECT_EQ(r.campaign_position, 0);
  EXPECT_EQ(r.campaign_name, "rows campaign");
  EXPECT_EQ(r.outcome, RunOutcome::kCompleted);
  EXPECT_EQ(r.reason, "profile done");
  EXPECT_TRUE(r.ended_at_utc);
  EXPECT_EQ(r.settings_json, R"({"seed": 7})");
  EXPECT_EQ(r.seed, 7);
  EXPECT_EQ(reader.run(second).outcome, RunOutcome::kAborted);
}

TEST_F(RunRowsTest, ARunStillRunningHasNoEndAndAnUnknownRunIsAnInputError) {
  std::int64_t open_run = 0;
  {
    ResultsStore store(db_path);
    open_run = store.begin_run(header("open", std::nullopt, 0));
    ResultsReader reader(db_path);
    const RunsRow r = reader.run(open_run);
    EXPECT_EQ(r.outcome, RunOutcome::kRunning);
    EXPECT_FALSE(r.ended_at_utc);
    EXPECT_EQ(r.campaign_name, "");
    EXPECT_FALSE(r.campaign_id);
    try {
      reader.run(9999);
      FAIL() << "no error for an unknown run";
    } catch (const InputError& e) {
      EXPECT_THAT(e.what(), HasSubstr("no run 9999"));
      EXPECT_THAT(e.what(), HasSubstr(db_path));
    }
  }
}

TEST_F(RunRowsTest, ACampaignListsItsRunsInCampaignOrder) {
  ResultsReader reader(db_path);
  const CampaignRecord c = reader.campaign(campaign);
  EXPECT_EQ(c.id, campaign);
  EXPECT_EQ(c.name, "rows campaign");
  EXPECT_EQ(c.run_ids, (std::vector<std::int64_t>{run, second}));
  try {
    reader.campaign(4242);
    FAIL() << "no error for an unknown campaign";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("no campaign 4242"));
  }
}

TEST_F(RunRowsTest, SamplesComeInTimeOrderTiesInTheOrderWritten) {
  ResultsReader reader(db_path);
  const std::vector<SampleRow> s = reader.samples(run);
  ASSERT_EQ(s.size(), 4u);
  EXPECT_DOUBLE_EQ(s[0].time_s, 0.0);
  EXPECT_DOUBLE_EQ(s[1].time_s, 0.1);
  EXPECT_DOUBLE_EQ(s[1].cycler_current_a, 10.1);
  EXPECT_TRUE(std::isnan(s[1].battery_current_a));  // NULL is kNoValue
  EXPECT_DOUBLE_EQ(s[2].time_s, 0.1);
  EXPECT_DOUBLE_EQ(s[2].cycler_current_a, 99);  // the second written at 0.1 s
  EXPECT_DOUBLE_EQ(s[2].battery_current_a, 98);
  EXPECT_DOUBLE_EQ(s[3].time_s, 0.2);
  EXPECT_TRUE(s[3].relay_closed);
  EXPECT_FALSE(s[0].relay_closed);
  EXPECT_DOUBLE_EQ(s[3].pack_voltage_v[0], 19.8);
  // The streaming form hands over the same rows in the same order.
  std::vector<double> streamed;
  reader.for_each_sample(run, [&](const SampleRow& r) { streamed.push_back(r.cycler_current_a); });
  EXPECT_EQ(streamed, (std::vector<double>{10.0, 10.1, 99, 10.2}));
  EXPECT_TRUE(reader.samples(second).empty());
}

// Each row has the packs it was written with, whichever of packs 3-8 they are:
// a reading missing from a row (NULL) is kNoValue there and nowhere else.
TEST_F(RunRowsTest, EachSampleCarriesThePackVoltagesOfItsOwnRow) {
  const std::int64_t packs_run = [&] {
    ResultsStore store(db_path);
    const std::int64_t id = store.begin_run(header("packs", std::nullopt, 0));
    SampleRow s;
    s.pack_voltage_v[0] = 20.0;  // packs 1 and 2 only
    s.pack_voltage_v[1] = 20.5;
    store.add_sample(id, s);
    s.time_s = 0.1;
    s.pack_voltage_v[4] = 21.0;  // pack 5 without packs 3 and 4
    store.add_sample(id, s);
    s.time_s = 0.2;
    s.pack_voltage_v = no_pack_voltages();
    s.pack_voltage_v[2] = 19.0;  // pack 3 alone
    s.pack_voltage_v[7] = 18.0;  // and pack 8
    store.add_sample(id, s);
    store.end_run(id, RunOutcome::kCompleted, "done", kStart + std::chrono::seconds(1));
    return id;
  }();
  ResultsReader reader(db_path);
  const std::vector<SampleRow> s = reader.samples(packs_run);
  ASSERT_EQ(s.size(), 3u);
  auto present = [](const SampleRow& r) {
    std::vector<std::pair<std::size_t, double>> out;
    for (std::size_t k = 0; k < r.pack_voltage_v.size(); ++k) {
      if (!std::isnan(r.pack_voltage_v[k])) out.emplace_back(k + 1, r.pack_voltage_v[k]);
    }
    return out;
  };
  using Packs = std::vector<std::pair<std::size_t, double>>;
  EXPECT_EQ(present(s[0]), (Packs{{1, 20.0}, {2, 20.5}}));
  EXPECT_EQ(present(s[1]), (Packs{{1, 20.0}, {2, 20.5}, {5, 21.0}}));
  EXPECT_EQ(present(s[2]), (Packs{{3, 19.0}, {8, 18.0}}));
}

TEST_F(RunRowsTest, EstimatesComeByTimeThenPack) {
  ResultsReader reader(db_path);
  const std::int64_t live = reader.find_analysis(run, "").id;
  std::vector<std::pair<int, double>> seen;
  reader.for_each_estimate(live, [&](const EstimateRow& e) { seen.emplace_back(e.pack, e.time_s); });
  EXPECT_EQ(seen, (std::vector<std::pair<int, double>>{{1, 0.0}, {2, 0.0}, {1, 0.1}, {2, 0.1}, {1, 0.2}, {2, 0.2}}));
  // All columns by default; the SoC alone when asked, the rest left kNoValue.
  std::vector<EstimateRow> all, soc;
  reader.for_each_estimate(live, [&](const EstimateRow& e) { all.push_back(e); });
  reader.for_each_estimate(live, [&](const EstimateRow& e) { soc.push_back(e); },
                           ResultsReader::EstimateColumns::kSocOnly);
  ASSERT_EQ(all.size(), 6u);
  ASSERT_EQ(soc.size(), 6u);
  for (std::size_t k = 0; k < all.size(); ++k) {
    EXPECT_EQ(soc[k].pack, all[k].pack);
    EXPECT_DOUBLE_EQ(soc[k].time_s, all[k].time_s);
    EXPECT_DOUBLE_EQ(soc[k].soc, all[k].soc);
    EXPECT_DOUBLE_EQ(soc[k].soc_std, 0.01);
    EXPECT_DOUBLE_EQ(all[k].voltage_est_v, 20.0);
    EXPECT_DOUBLE_EQ(all[k].innovation_v, 0.0);
    EXPECT_DOUBLE_EQ(all[k].nis, 0.5);
    EXPECT_TRUE(std::isnan(soc[k].voltage_est_v) && std::isnan(soc[k].innovation_v) && std::isnan(soc[k].nis));
  }
  EXPECT_DOUBLE_EQ(all[2].soc, 0.8);  // pack 1 at 0.1 s
  std::size_t n = 0;
  reader.for_each_estimate(reanalysis, [&](const EstimateRow&) { ++n; });
  EXPECT_EQ(n, 0u);  // the re-analysis wrote none
}

TEST_F(RunRowsTest, PredictionsComeInTimeOrderTheStringsFirstWithTheirVerdicts) {
  ResultsReader reader(db_path);
  const auto p = reader.predictions(reader.find_analysis(run, "").id);
  ASSERT_EQ(p.size(), 3u);
  EXPECT_DOUBLE_EQ(p[0].time_s, 0.5);
  EXPECT_EQ(p[0].pack, 1);
  EXPECT_EQ(p[0].verdict, Verdict::kSafe);
  EXPECT_DOUBLE_EQ(p[1].time_s, 1.0);
  EXPECT_FALSE(p[1].pack);
  EXPECT_EQ(p[1].verdict, Verdict::kUncertain);
  EXPECT_DOUBLE_EQ(p[1].soc_eom_median, 0.3);
  EXPECT_DOUBLE_EQ(p[1].eod_time_median_s, 101.0);
  EXPECT_TRUE(std::isnan(p[1].eod_time_min_s));
  EXPECT_EQ(p[2].pack, 2);
  EXPECT_EQ(p[2].verdict, Verdict::kUnsafe);
  const auto again = reader.predictions(reanalysis);
  ASSERT_EQ(again.size(), 1u);
  EXPECT_DOUBLE_EQ(again[0].soc_eom_median, 0.7);
}

TEST_F(RunRowsTest, ParasiticEstimatesComeInTimeOrderWithTheirEpisode) {
  ResultsReader reader(db_path);
  std::vector<ParasiticRow> q;
  reader.for_each_parasitic(reader.find_analysis(run, "").id, [&](const ParasiticRow& r) { q.push_back(r); });
  ASSERT_EQ(q.size(), 2u);
  EXPECT_DOUBLE_EQ(q[0].time_s, 0.1);
  EXPECT_EQ(q[0].episode, 0);  // NULL: not recorded
  EXPECT_DOUBLE_EQ(q[1].time_s, 0.2);
  EXPECT_EQ(q[1].episode, 1);
  EXPECT_DOUBLE_EQ(q[1].R_p_median_ohm, 10.1);
}

TEST_F(RunRowsTest, EventsAreTheRunsAndTheChosenAnalysissInTimeOrder) {
  ResultsReader reader(db_path);
  const auto live = reader.events(run, reader.find_analysis(run, "").id);
  ASSERT_EQ(live.size(), 3u);
  EXPECT_EQ(live[0].kind, EventKind::kRelaySwitch);
  EXPECT_EQ(live[1].kind, EventKind::kDetection);
  EXPECT_EQ(live[1].detail, "live detection");
  EXPECT_EQ(live[2].kind, EventKind::kCutoff);
  EXPECT_DOUBLE_EQ(live[2].time_s, 0.2);
  const auto again = reader.events(run, reanalysis);
  ASSERT_EQ(again.size(), 3u);
  EXPECT_EQ(again[1].detail, "reanalysis detection");
  EXPECT_DOUBLE_EQ(again[1].time_s, 0.12);
}

TEST_F(RunRowsTest, AnUnknownStoredTextNamesTheTableColumnRowAndValue) {
  tamper("UPDATE predictions SET verdict = 'maybe' WHERE time_s = 1.0 AND pack = 2");
  tamper("UPDATE events SET kind = 'earthquake' WHERE detail = 'pack 1 at 17 V'");
  tamper("PRAGMA ignore_check_constraints = ON; UPDATE runs SET outcome = 'exploded' WHERE experiment_name = 'second'");
  ResultsReader reader(db_path);
  const std::int64_t live = reader.find_analysis(run, "").id;
  auto message = [](auto&& f) -> std::string {
    try {
      f();
    } catch (const StoreError& e) {
      return e.what();
    }
    return "no error";
  };
  const std::string verdict = message([&] { reader.predictions(live); });
  EXPECT_THAT(verdict, HasSubstr("predictions.verdict of row"));
  EXPECT_THAT(verdict, HasSubstr("'maybe'"));
  EXPECT_THAT(verdict, HasSubstr("safe, uncertain, unsafe"));
  EXPECT_THAT(verdict, HasSubstr(db_path));
  const std::string kind = message([&] { reader.events(run, live); });
  EXPECT_THAT(kind, HasSubstr("events.kind of row"));
  EXPECT_THAT(kind, HasSubstr("'earthquake'"));
  const std::string outcome = message([&] { reader.run(second); });
  EXPECT_THAT(outcome, HasSubstr(fmt::format("runs.outcome of row {} is 'exploded'", second)));
  // The rows that are fine still read.
  EXPECT_EQ(reader.run(run).outcome, RunOutcome::kCompleted);
  EXPECT_EQ(reader.predictions(reanalysis).size(), 1u);
}

}  // namespace
}  // namespace hilstand::store
