// RunSettings: the live analysis's settings (run_settings, from the
// experiment) and the ones a re-analysis reads back from the run's record
// (settings_from_run, from experiments::settings_json) are the same settings.

#include <gtest/gtest.h>

#include <string>

#include "analysis/make_analysis.h"
#include "analysis/run_settings.h"
#include "common/error.h"
#include "experiments/experiment.h"

namespace hilstand::analysis {
namespace {

const std::string kSource = HILSTAND_SOURCE_DIR;

experiments::Experiment paper_experiment(const std::string& name) {
  auto loaded = experiments::read_experiment(kSource + "/experiments/" + name);
  EXPECT_TRUE(loaded.ok());
  return std::move(*loaded.value);
}

void expect_same(const RunSettings& a, const RunSettings& b) {
  // Every field, as recorded with an analysis.
  EXPECT_EQ(records::to_json(with_settings({}, a)), records::to_json(with_settings({}, b)));
  EXPECT_DOUBLE_EQ(a.prediction_interval_s, b.prediction_interval_s);
  EXPECT_DOUBLE_EQ(a.load_bound_fraction, b.load_bound_fraction);
  EXPECT_DOUBLE_EQ(a.cutoff_v, b.cutoff_v);
  EXPECT_EQ(a.seed, b.seed);
  EXPECT_EQ(a.flight_plan_path, b.flight_plan_path);
  ASSERT_EQ(a.packs.size(), b.packs.size());
  for (std::size_t k = 0; k < a.packs.size(); ++k) {
    EXPECT_EQ(a.packs[k].battery_path, b.packs[k].battery_path);
    EXPECT_DOUBLE_EQ(a.packs[k].q_max_c, b.packs[k].q_max_c);
    EXPECT_DOUBLE_EQ(a.packs[k].R_s_ohm, b.packs[k].R_s_ohm);
  }
}

TEST(RunSettings, WhatARunRecordsReadsBackAsTheSettingsItsLiveAnalysisUsed) {
  for (const char* name : {"paper-nominal.toml", "paper-rp1.toml"}) {
    SCOPED_TRACE(name);
    const experiments::Experiment e = paper_experiment(name);
    const RunSettings live = run_settings(e);
    expect_same(live, settings_from_run(records::to_json(experiments::run_record(e)), "run 1"));
    EXPECT_EQ(live.packs.size(), e.battery.packs.size());
    EXPECT_DOUBLE_EQ(live.cutoff_v, e.safety.pack_min_voltage_v);
    EXPECT_EQ(live.flight_plan_path, e.flight_plan_path);
  }
}

TEST(RunSettings, ARecordWithoutAKeyTheAnalysisNeedsNamesIt) {
  try {
    settings_from_run(R"({"prognoser": {"prediction_interval_s": 30, "load_bound_fraction": 0.3}})", "db run 4");
    FAIL() << "a record without detection_threshold_a was accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("db run 4"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("/prognoser/detection_threshold_a"), std::string::npos) << e.what();
  }
}

// The live analysis takes the packs the experiment loaded; a re-analysis
// reads the same files again: the same parameters either way.
TEST(MakeAnalysis, TheExperimentsPacksAndTheFilesItNamesGiveTheSameInputs) {
  const experiments::Experiment e = paper_experiment("paper-nominal.toml");
  const RunSettings s = run_settings(e);
  const AnalysisInputs live = inputs_from_experiment(e, s);
  const AnalysisInputs offline = inputs_from_files(s, RunFiles({}, ""));
  // From the files as read when the experiment was validated (what a run stores), none read again.
  const AnalysisInputs stored = inputs_from_files(s, RunFiles(e.inputs, "/nonexistent"));
  ASSERT_EQ(stored.packs.size(), live.packs.size());
  ASSERT_EQ(stored.demand.size(), live.demand.size());
  for (std::size_t k = 0; k < live.packs.size(); ++k) EXPECT_DOUBLE_EQ(stored.packs[k].C_b1_f, live.packs[k].C_b1_f);
  for (std::size_t i = 0; i < live.demand.size(); i += 97) {
    EXPECT_DOUBLE_EQ(live.demand.power_w(i), stored.demand.power_w(i));
  }
  ASSERT_EQ(live.packs.size(), offline.packs.size());
  for (std::size_t k = 0; k < live.packs.size(); ++k) {
    EXPECT_DOUBLE_EQ(live.packs[k].q_max_c, offline.packs[k].q_max_c);
    EXPECT_DOUBLE_EQ(live.packs[k].R_s_ohm, offline.packs[k].R_s_ohm);
    EXPECT_DOUBLE_EQ(live.packs[k].C_b1_f, offline.packs[k].C_b1_f);
  }
  ASSERT_EQ(live.demand.size(), offline.demand.size());
  for (std::size_t i = 0; i < live.demand.size(); i += 97) {
    EXPECT_DOUBLE_EQ(live.demand.power_w(i), offline.demand.power_w(i));
  }
}

}  // namespace
}  // namespace hilstand::analysis
