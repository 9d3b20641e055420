// The run record (records/run_record.h): what `hilstand run` stores of each
// run, made from the experiment and read back by everything that reads a run.

#include "records/run_record.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <nlohmann/json.hpp>

#include "common/error.h"
#include "experiments/experiment.h"
#include "support/paths.h"

namespace hilstand::records {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

// A record exactly as the hilstand before record versions wrote it (the
// paper's nominal run, taken from a results file of that build).
constexpr const char* kUnversionedRecord =
    R"json({"name":"paper-nominal","description":"Sample flight replayed on B1,2 with no parasitic load (paper Section 7)",)json"
    R"json("variation":"","seed":1,"stand":{"kind":"simulated_rig","rig_path":"profiles/rigs/edge540-stand.toml",)json"
    R"json("channel":1,"cycler_uri":"","relay_uri":"","load":"relays"},"battery":{"initial_soc":1.0,"packs":[)json"
    R"json({"battery_path":"profiles/batteries/edge540-pack.toml","q_max_c":23685.96,"R_s_ohm":0.019,)json"
    R"json("q_max_override":true,"R_s_override":true},{"battery_path":"profiles/batteries/edge540-pack.toml",)json"
    R"json("q_max_c":23591.4,"R_s_ohm":0.021,"q_max_override":true,"R_s_override":true}]},)json"
    R"json("profile_path":"profiles/currents/edge540-sample-b12.csv","profile_end_s":810.0,"profile_mode":"direct",)json"
    R"json("flight_plan_path":"profiles/flightplans/edge540-sample.toml","parasitic":[],"safety":{)json"
    R"json("pack_min_voltage_v":17.0,"pack_max_voltage_v":21.25,"max_discharge_current_a":100.0,)json"
    R"json("max_charge_current_a":0.0,"watchdog_s":2.0,"on_controller_loss":"stop"},"prognoser":{)json"
    R"json("prediction_interval_s":30.0,"load_bound_fraction":0.3,"detection_threshold_a":0.5},)json"
    R"json("metadata":{"operator":"your name","pack_serials":["B1","B2"],"notes":"simulated rig; paper Section 7 nominal case"}})json";

TEST(RunRecord, EveryShippedExperimentReadsBackAsItWasRecorded) {
  int experiments = 0;
  for (const auto& entry : fs::directory_iterator(testing::source("experiments"))) {
    if (entry.path().extension() != ".toml") continue;
    const auto loaded = experiments::read_plan(entry.path().string());
    ASSERT_TRUE(loaded.ok()) << entry.path();
    for (const experiments::Experiment& e : loaded.value->experiments) {
      const RunRecord made = experiments::run_record(e);
      const std::string stored = to_json(made);
      const RunRecord read = read_run_record(stored, e.name);
      EXPECT_THAT(read.absent, ::testing::IsEmpty()) << e.name;
      EXPECT_EQ(to_json(read), stored) << e.name;
      EXPECT_EQ(read.packs.size(), e.battery.packs.size());
      EXPECT_EQ(read.prognoser.prediction_interval_s, e.prognoser.prediction_interval_s);
      EXPECT_EQ(read.procedure.has_value(), e.procedure.has_value());
      EXPECT_EQ(read.parasitic.size(), e.parasitic.size());
      ++experiments;
    }
  }
  EXPECT_GE(experiments, 20);  // the campaigns' runs as well as the single experiments
}

TEST(RunRecord, ARecordFromBeforeRecordVersionsReadsWholeAsVersionOne) {
  const RunRecord r = read_run_record(kUnversionedRecord, "run 1");
  EXPECT_EQ(r.version, 1);
  EXPECT_THAT(r.absent, ::testing::IsEmpty());
  ASSERT_EQ(r.packs.size(), 2u);
  EXPECT_EQ(r.packs[1].q_max_c, 23591.4);
  EXPECT_TRUE(r.packs[1].R_s_override);
  EXPECT_EQ(r.profile_end_s, 810.0);
  EXPECT_EQ(r.flight_plan_path, "profiles/flightplans/edge540-sample.toml");
  EXPECT_EQ(r.prognoser.detection_threshold_a, 0.5);
  EXPECT_EQ(r.metadata.pack_serials, (std::vector<std::string>{"B1", "B2"}));
  EXPECT_NO_THROW(require_analysis_keys(r, "run 1"));
  // Written again it differs only by the version it now says.
  nlohmann::json again = nlohmann::json::parse(to_json(r));
  EXPECT_EQ(again["record_version"], 1);
  again.erase("record_version");
  EXPECT_EQ(again, nlohmann::json::parse(kUnversionedRecord));
}

TEST(RunRecord, AnEmptyRecordReadsButAnAnalysisOfItNamesWhatIsMissing) {
  // What a run from before the settings were recorded holds (schema version 1).
  const RunRecord r = read_run_record("{}", "run 3");
  EXPECT_THAT(r.absent, ::testing::Contains("/prognoser/prediction_interval_s"));
  EXPECT_THAT(r.absent, ::testing::Contains("/battery/packs"));
  try {
    require_analysis_keys(r, "run 3");
    FAIL() << "an analysis of an empty record must be refused";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("run 3"));
    EXPECT_THAT(e.what(), HasSubstr("'/prognoser/prediction_interval_s'"));
    EXPECT_THAT(e.what(), HasSubstr("give it in the prognoser file"));
  }
}

TEST(RunRecord, AKeyOfTheWrongTypeANewerVersionOrNoObjectIsRefusedByName) {
  try {
    (void)read_run_record(R"({"battery": {"initial_soc": 1, "packs": [{"q_max_c": "big"}]}})", "run 4");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("'/battery/packs/0/q_max_c' as string, not the number"));
  }
  try {
    (void)read_run_record(R"({"record_version": 2})", "run 5");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("record version 2"));
    EXPECT_THAT(e.what(), HasSubstr("reads versions 1 to 1"));
  }
  EXPECT_THROW((void)read_run_record("[1, 2]", "run 6"), InputError);
  EXPECT_THROW((void)read_run_record("not json", "run 6"), InputError);
}

// [prognoser] completion_samples: read, recorded with the run (only when
// given, so a record without it reads as the prognoser's default), refused
// out of range by line.
TEST(RunRecord, TheCompletionSampleCountIsAnExperimentKeyRecordedWithTheRun) {
  const std::string path = testing::source("experiments/paper-nominal.toml");
  const std::string text = testing::read_text(path);
  const auto at = text.find("[prognoser]\n");
  ASSERT_NE(at, std::string::npos);
  auto with = [&](const std::string& line) {
    std::string t = text;
    t.insert(at + 12, line + "\n");
    return experiments::parse_experiment(path, t);
  };
  const auto plain = experiments::parse_experiment(path, text);
  ASSERT_TRUE(plain.ok());
  EXPECT_FALSE(plain.value->prognoser.completion_samples.has_value());
  EXPECT_EQ(to_json(experiments::run_record(*plain.value)).find("completion_samples"), std::string::npos);
  const auto many = with("completion_samples = 20000");
  ASSERT_TRUE(many.ok());
  const RunRecord r = read_run_record(to_json(experiments::run_record(*many.value)), "run 1");
  EXPECT_EQ(r.prognoser.completion_samples, 20000u);
  const auto bad = with("completion_samples = 2000000");
  ASSERT_FALSE(bad.ok());
  EXPECT_THAT(bad.diagnostics.at(0).message, HasSubstr("completion_samples: expected 0 (no probability) to 1000000"));
}

TEST(RunRecord, OnePredictionIntervalRangeForTheExperimentAndThePrognoserFile) {
  EXPECT_EQ(check_prediction_interval(0.1), "");
  EXPECT_EQ(check_prediction_interval(3600), "");
  EXPECT_THAT(check_prediction_interval(0.05), HasSubstr("0.1 s (one sample) to 3600 s"));
  EXPECT_NE(check_prediction_interval(3601), "");
  EXPECT_NE(check_prediction_interval(-1), "");
}

}  // namespace
}  // namespace hilstand::records
