// [profile] procedure: a Maccor procedure the cycler runs, read, checked and
// dry-run with the experiment before anything is energised. The shipped
// experiment reads, with its length from the dry run; a procedure the tester
// would refuse, one that draws more than [safety] allows, one that never
// reaches its End on the packs' model, and a [profile] with both a profile
// and a procedure are refused, naming the file and what to change.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <regex>

#include "experiments/experiment.h"
#include "experiments/string_cell.h"
#include "maccor/procedure_text.h"
#include "model/battery_file.h"
#include "support/paths.h"
#include "support/temp_dir.h"

namespace hilstand::experiments {
namespace {

using ::testing::HasSubstr;
using testing::read_text;
using testing::source;
using testing::TempDir;

// The shipped experiment with absolute paths and `procedure` as its [profile] procedure.
std::string experiment_with(const TempDir& dir, const std::string& procedure, const std::string& extra_profile = "") {
  std::string text = read_text(source("experiments/characterize-procedure.toml"));
  text = std::regex_replace(text, std::regex("\"\\.\\./"), std::string("\"") + source(""));
  text = std::regex_replace(text, std::regex("procedure = \"characterize-string.000\""),
                            "procedure = \"" + procedure + "\"" + extra_profile);
  return dir.write("experiment.toml", text);
}

std::string all_diagnostics(const Loaded<Experiment>& loaded) {
  std::string out;
  for (const Diagnostic& d : loaded.diagnostics) out += d.format() + "\n";
  return out;
}

TEST(MaccorProcedureExperiment, TheShippedOneReadsWithItsLengthFromTheDryRun) {
  TempDir dir;
  const Loaded<Experiment> loaded =
      read_experiment(experiment_with(dir, source("experiments/characterize-string.000")));
  ASSERT_TRUE(loaded.ok()) << all_diagnostics(loaded);
  const Experiment& e = *loaded.value;
  ASSERT_TRUE(e.cycler_procedure);
  EXPECT_EQ(e.cycler_procedure->steps.size(), 9u);
  EXPECT_TRUE(e.profile.time_s.empty());

  // The dry run the reader made is the one a StringCell of the two packs gives.
  const BatteryParams pack = load_battery_file(source("profiles/batteries/edge540-pack.toml")).params;
  StringCell cell(BatteryString({pack, pack}, 1.0));
  maccor::ExecutionOptions options;
  options.capacity_ah = pack.C_max_c / 3600.0;
  const maccor::Execution dry = maccor::execute(*e.cycler_procedure, cell, options);
  ASSERT_TRUE(dry.reached_end);
  EXPECT_DOUBLE_EQ(e.cycler_procedure_expected_s, dry.duration_s);
  EXPECT_DOUBLE_EQ(planned_duration_s(e), dry.duration_s);

  // Stored with the run as what it played, and recorded as a procedure.
  const InputFile* stored = find_input(e.inputs, InputRole::kProfile, e.cycler_procedure_path);
  ASSERT_NE(stored, nullptr);
  EXPECT_EQ(stored->content, read_text(source("experiments/characterize-string.000")));
  const records::RunRecord record = run_record(e);
  EXPECT_EQ(record.profile_mode, "procedure");
  EXPECT_EQ(record.profile_path, e.cycler_procedure_path);
}

TEST(MaccorProcedureExperiment, AProfileAndAProcedureTogetherAreRefused) {
  TempDir dir;
  const Loaded<Experiment> loaded = read_experiment(experiment_with(
      dir, source("experiments/characterize-string.000"),
      "\ncurrent = \"" + source("profiles/currents/edge540-sample-b12.csv") + "\""));
  ASSERT_FALSE(loaded.ok());
  EXPECT_THAT(all_diagnostics(loaded), HasSubstr("[profile] takes 'procedure'"));
}

TEST(MaccorProcedureExperiment, ACurrentBeyondTheSafetyLimitIsRefusedNamingTheStepAndTheLimit) {
  TempDir dir;
  std::string text = read_text(experiment_with(dir, source("experiments/characterize-string.000")));
  text = std::regex_replace(text, std::regex("max_discharge_current = \\{ value = 40"), "max_discharge_current = { value = 10");
  const Loaded<Experiment> loaded = read_experiment(dir.write("low-limit.toml", text));
  ASSERT_FALSE(loaded.ok());
  const std::string all = all_diagnostics(loaded);
  EXPECT_THAT(all, HasSubstr("characterize-string.000"));
  EXPECT_THAT(all, HasSubstr("step 3"));
  EXPECT_THAT(all, HasSubstr("max_discharge_current, 10 A"));
}

TEST(MaccorProcedureExperiment, AProcedureThatNeverReachesItsEndOnThePacksModelIsRefused) {
  TempDir dir;
  // A discharge whose only end is ten hours: the 6.5 Ah packs are empty long before.
  const std::string never = dir.write(
      "never.000", maccor::procedure(maccor::step("Rest", "", "", maccor::end_entry("StepTime", " = ", "002", "00:01:00")) +
                                     maccor::step("Dischrge", "Current", "3.25",
                                                  maccor::end_entry("StepTime", "&gt;= ", "003", "10:00:00")) +
                                     maccor::step("End", "", "", "")));
  const Loaded<Experiment> loaded = read_experiment(experiment_with(dir, never));
  ASSERT_FALSE(loaded.ok());
  const std::string all = all_diagnostics(loaded);
  EXPECT_THAT(all, HasSubstr("does not reach its End on the battery model"));
  EXPECT_THAT(all, HasSubstr("hilstand simulate"));
}

TEST(MaccorProcedureExperiment, AFileThatIsNotAProcedureIsRefusedAtItsLine) {
  TempDir dir;
  const std::string bad = dir.write("bad.000", maccor::procedure(maccor::step("Rest", "", "",
      maccor::end_entry("StepTme", " = ", "002", "00:01:00")) + maccor::step("End", "", "", "")));
  const Loaded<Experiment> loaded = read_experiment(experiment_with(dir, bad));
  ASSERT_FALSE(loaded.ok());
  EXPECT_THAT(all_diagnostics(loaded), HasSubstr("bad.000:"));
  EXPECT_THAT(all_diagnostics(loaded), HasSubstr("StepTme"));
}

}  // namespace
}  // namespace hilstand::experiments
