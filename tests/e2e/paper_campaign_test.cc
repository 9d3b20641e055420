// The paper campaign end to end, as a user runs it: `hilstand run
// experiments/paper-campaign.toml` on the simulated rig (hilstand starts
// hilstand-sim itself, in virtual time), checked in the database it wrote.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <map>

#include "e2e_fixture.h"

namespace hilstand::e2e {
namespace {

using ::testing::HasSubstr;

constexpr double kProfileEndS = 810.0;

const store::RunSummary* find_run(const std::vector<store::RunSummary>& all, const std::string& name) {
  for (const auto& r : all) {
    if (r.name == name) return &r;
  }
  return nullptr;
}

// Runs the campaign twice at once (two processes, two databases): the
// must-show figures come from the first, and the second must have written the
// same samples, every column of every row.
TEST(PaperCampaign, EndsAsThePaperSaysAndReplaysIdentically) {
  TempDir dir;
  const std::string campaign = source("experiments/paper-campaign.toml");
  const std::string db_a = dir.file("a.db"), db_b = dir.file("b.db");
  auto a = start_hilstand_run(dir, campaign, db_a, {"--quiet"}, {}, "a.log");
  auto b = start_hilstand_run(dir, campaign, db_b, {"--quiet"}, {}, "b.log");
  ASSERT_EQ(a->wait(300s), 0) << a->output();
  ASSERT_EQ(b->wait(300s), 0) << b->output();

  const auto all = runs(db_a);
  ASSERT_EQ(all.size(), 4u);
  const std::map<std::string, std::optional<double>> injected = {
      {"paper-nominal", std::nullopt}, {"paper-rp10", 10.0}, {"paper-rp5", 5.0}, {"paper-rp1", 1.0}};
  for (const auto& [name, rp_ohm] : injected) {
    SCOPED_TRACE(name);
    const store::RunSummary* r = find_run(all, name);
    ASSERT_NE(r, nullptr);
    EXPECT_EQ(r->outcome, RunOutcome::kCompleted) << r->reason;
    ASSERT_TRUE(r->duration_s.has_value());
    if (rp_ohm) {
      ASSERT_TRUE(r->rp_estimate_ohm.has_value());
      EXPECT_NEAR(*r->rp_estimate_ohm, *rp_ohm, 0.05 * *rp_ohm);
      RecordProperty(name + "_rp_estimate_ohm", std::to_string(*r->rp_estimate_ohm));
    }
    if (name == "paper-rp1") continue;
    // The whole 810 s profile, every 100 ms sample of it, and no cut-off.
    // Then the stop: its last reading is the final sample, 0.9 s later.
    EXPECT_NEAR(*r->duration_s, kProfileEndS + 0.9, 0.05);
    EXPECT_EQ(r->sample_count, 8101);
    EXPECT_FALSE(r->cutoff_time_s.has_value());
    EXPECT_THAT(r->reason, HasSubstr("profile done"));
  }
  // The prognoser does not call the nominal flight unsafe.
  EXPECT_FALSE(find_run(all, "paper-nominal")->first_unsafe_time_s.has_value());

  // 1 ohm: the pack cut-off ends the run as planned, well before the profile
  // ends, and the prognoser called it unsafe at least 60 s before that.
  const store::RunSummary* rp1 = find_run(all, "paper-rp1");
  ASSERT_TRUE(rp1->cutoff_time_s.has_value());
  EXPECT_LT(*rp1->duration_s, kProfileEndS - 100);
  EXPECT_NEAR(*rp1->cutoff_time_s + 0.9, *rp1->duration_s, 0.15);  // the stop's final sample after the cut-off
  EXPECT_THAT(rp1->reason, HasSubstr("cut-off"));
  ASSERT_TRUE(rp1->first_unsafe_time_s.has_value());
  EXPECT_GT(*rp1->first_unsafe_time_s, 200.0);  // not before the load is switched in
  EXPECT_LE(*rp1->first_unsafe_time_s, *rp1->cutoff_time_s - 60.0);
  const auto kinds = event_kinds(db_a, rp1->id);
  EXPECT_EQ(std::count(kinds.begin(), kinds.end(), "cutoff"), 1);
  const double min_pack_v =
      scalar_double(db_a, "SELECT min(min(pack1_voltage_v, pack2_voltage_v)) FROM samples WHERE run_id = " +
                              std::to_string(rp1->id));
  EXPECT_LE(min_pack_v, 17.0);
  EXPECT_GT(min_pack_v, 16.9);  // ended within one sample of crossing
  RecordProperty("rp1_cutoff_s", std::to_string(*rp1->cutoff_time_s));
  RecordProperty("rp1_first_unsafe_s", std::to_string(*rp1->first_unsafe_time_s));

  // Same seeds, same samples.
  store::ResultsReader ra(db_a), rb(db_b);
  const auto all_b = rb.list_runs();
  ASSERT_EQ(all_b.size(), all.size());
  for (const auto& r : all) {
    SCOPED_TRACE(r.name);
    const store::RunSummary* other = find_run(all_b, r.name);
    ASSERT_NE(other, nullptr);
    const auto sa = ra.export_table(r.id, store::ExportTable::kSamples);
    const auto sb = rb.export_table(other->id, store::ExportTable::kSamples);
    EXPECT_EQ(sa.columns, sb.columns);
    ASSERT_EQ(sa.rows.size(), sb.rows.size());
    ASSERT_GT(sa.rows.size(), 3000u);
    ASSERT_GE(sa.columns.size(), 9u);  // time, set point, currents, voltages, relay, R_p
    // Every sample until the stop; the stop's final sample is taken after the
    // relays were commanded open on the relay board's own link, which in
    // virtual time nothing orders against the cycler's clock, so its readings
    // may differ by the resistor's last milliseconds (src/runner/README.md).
    std::size_t differing = 0;
    for (std::size_t i = 0; i + 1 < sa.rows.size(); ++i) {
      if (sa.rows[i] != sb.rows[i]) ++differing;
    }
    EXPECT_EQ(differing, 0u) << "of " << sa.rows.size() - 1 << " rows before the stop's final sample";
    EXPECT_EQ(sa.rows.back()[0], sb.rows.back()[0]) << "the final sample's time";
  }
}

}  // namespace
}  // namespace hilstand::e2e
