// `hilstand validate PROC.000` on Maccor procedures: the public files, each
// printed as a numbered table with no problem; a procedure of our own that
// the tester would refuse, each problem named, exit 2; a file that does not
// read, its line and field named, exit 2.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "support/shell_command.h"
#include "support/temp_dir.h"

namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

hilstand::testing::CommandResult run(const std::string& args) {
  return hilstand::testing::run_shell(std::string(HILSTAND_BINARY_DIR) + "/bin/hilstand " + args);
}
const fs::path kProcedures = fs::path(HILSTAND_SHARED_DATA_DIR) / "real" / "procedures";

const char* kHeader =
    "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\r\n<MaccorTestProcedure>\r\n  <header/>\r\n  <ProcSteps>\r\n";
const char* kFooter = "  </ProcSteps>\r\n</MaccorTestProcedure>\r\n";

std::string rest_to(const std::string& goto_step) {
  return "    <TestStep><StepType>  Rest  </StepType><StepMode>        </StepMode><StepValue></StepValue>"
         "<Limits/><Ends><EndEntry><EndType>StepTime</EndType><SpecialType> </SpecialType><Oper> = </Oper>"
         "<Step>" + goto_step + "</Step><Value>00:00:05</Value></EndEntry></Ends><Reports/></TestStep>\r\n";
}

TEST(ProcedureCli, EveryPublicProcedureValidatesAsANumberedTable) {
  if (!fs::is_directory(kProcedures)) GTEST_SKIP() << "the public data is not here: " << kProcedures;
  const auto r = run("validate " + (kProcedures / "beep-EXP.000").string() + " --max-current 20 --capacity 4.84");
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("beep-EXP.000: 23 steps (Maccor procedure, editor 1.5.7006.32043, format 11)"));
  EXPECT_THAT(r.output, HasSubstr("   6  Charge    charge at 2C, then 4.2 V (CC-CV)"));
  EXPECT_THAT(r.output, HasSubstr("   9  Loop 1    loop 1: again from its Do, 30 passes in all"));
  EXPECT_THAT(r.output, HasSubstr("no problems found"));
  for (const char* f : {"beep-diagnosticV1.000", "beep-diagnosticV2.000", "beep-diagnosticV3.000", "beep-drivingV1.000"}) {
    const auto each = run("validate " + (kProcedures / f).string());
    EXPECT_EQ(each.status, 0) << f << "\n" << each.output;
    EXPECT_THAT(each.output, HasSubstr("no problems found")) << f;
  }
}

TEST(ProcedureCli, AProcedureTheTesterWouldRefuseIsShownWithEachProblemAndExitsTwo) {
  hilstand::testing::TempDir dir;
  const std::string path = dir.write("bad.000", std::string(kHeader) + rest_to("007") + kFooter);
  const auto r = run("validate " + path);
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("   1  Rest      rest"));
  EXPECT_THAT(r.output, HasSubstr("2 problem(s):"));
  EXPECT_THAT(r.output, HasSubstr("goes to step 7, and the procedure has 1 steps"));
  EXPECT_THAT(r.output, HasSubstr("no End step"));
}

TEST(ProcedureCli, AProcedureThatDoesNotReadNamesTheLineStepAndFieldAndExitsTwo) {
  hilstand::testing::TempDir dir;
  std::string text = std::string(kHeader) + rest_to("002") + kFooter;
  text.replace(text.find("StepTime"), 8, "StepTme");
  const std::string path = dir.write("typo.000", text);
  const auto r = run("validate " + path);
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr(path + ":5:0: step 1, EndEntry/EndType: 'StepTme' is not an end type"));
  EXPECT_THAT(r.output, HasSubstr("nothing of it was used"));
}

const std::string kCharacterize = std::string(HILSTAND_SOURCE_DIR) + "/experiments/characterize-pack.000";
const std::string kPack = std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/edge540-pack.toml";

// The dry run of the shipped characterization procedure on the pack it was
// written for: every step with what ended it, the loop's pulses until the
// voltage end takes the run out of the loop, End reached; its records read
// back as recorded data.
TEST(ProcedureCli, TheShippedCharacterizationDryRunsToItsEndOnThePack) {
  hilstand::testing::TempDir dir;
  const std::string out = dir.file("records.csv");
  const auto r = run("simulate --battery " + kPack + " --procedure " + kCharacterize + " --out " + out);
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("11 steps on"));
  EXPECT_THAT(r.output, HasSubstr("voltage <= 17.2 V"));     // the C/2 discharge ended on its voltage
  EXPECT_THAT(r.output, HasSubstr("current <= 0.325 A"));    // the CC-CV charge on its current
  EXPECT_THAT(r.output, HasSubstr("voltage <= 17.3 V"));     // the last pulse left the loop
  EXPECT_THAT(r.output, HasSubstr("reached End: "));
  EXPECT_THAT(r.output, HasSubstr("  step 9: loop count = 30"));  // never reached 30 pulses
  const auto inspect = run("inspect " + out);
  EXPECT_EQ(inspect.status, 0) << inspect.output;
  EXPECT_THAT(inspect.output, HasSubstr("current                -3.25 .. 20           A"));
}

TEST(ProcedureCli, ADryRunOfWhatCannotBeExecutedIsRefusedBeforeItStarts) {
  hilstand::testing::TempDir dir;
  const std::string path = dir.write(
      "formula.000",
      std::string(kHeader) +
          "    <TestStep><StepType>Chg Func</StepType><StepMode>Current </StepMode><StepValue>0|CRATE</StepValue>"
          "<Limits/><Ends><EndEntry><EndType>Voltage </EndType><SpecialType> </SpecialType><Oper>&gt;= </Oper>"
          "<Step>002</Step><Value>4.2</Value></EndEntry></Ends><Reports/></TestStep>\r\n"
          "    <TestStep><StepType>  End   </StepType><StepMode>        </StepMode><StepValue></StepValue>"
          "</TestStep>\r\n" +
          kFooter);
  const auto r = run("simulate --battery " + kPack + " --procedure " + path);
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("step 1 (Chg Func): a formula step is not executed"));
  EXPECT_EQ(run("simulate --battery " + kPack).status, 2);  // neither a profile nor a procedure
}

}  // namespace
