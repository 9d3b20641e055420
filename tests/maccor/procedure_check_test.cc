// What a procedure check finds (maccor/procedure_check.h): each kind of
// problem made to happen in a small procedure of our own, and a sound
// procedure left alone; and the steps table validate prints.

#include "maccor/procedure_check.h"

#include <gtest/gtest.h>

#include "procedure_text.h"

namespace hilstand::maccor {
namespace {

const std::string kSafety = end_entry("Voltage", "&gt;=", "004", "4.25") + end_entry("Voltage", "&lt;=", "004", "2.9");
const std::string kEnd = step("End", "", "", "");

std::vector<ProblemKind> kinds(const std::vector<ProcedureProblem>& problems) {
  std::vector<ProblemKind> out;
  for (const auto& p : problems) out.push_back(p.kind);
  return out;
}

TEST(MaccorProcedureCheck, ASoundCycleHasNoProblem) {
  const ProcedureFile p = read(step("Charge", "Current", "1.0", end_entry("Current", "&lt;=", "002", "0.05") + kSafety,
                                    "<Voltage>4.2</Voltage>") +
                               step("Rest", "", "", end_entry("StepTime", "=", "003", "00:10:00")) +
                               step("Dischrge", "Current", "2.0", end_entry("Voltage", "&lt;=", "004", "3.0")) + kEnd);
  EXPECT_TRUE(check_procedure(p, {.max_current_a = 5.0}).empty());
}

TEST(MaccorProcedureCheck, AGotoToAMissingStepIsFoundWithTheEntryThatMakesIt) {
  const ProcedureFile p = read(step("Rest", "", "", end_entry("StepTime", "=", "009", "5")) + kEnd);
  const auto problems = check_procedure(p);
  ASSERT_EQ(kinds(problems), std::vector{ProblemKind::kGotoMissingStep});
  EXPECT_EQ(problems[0].step, 1);
  EXPECT_EQ(problems[0].message, "step 1: the end entry 'step time = 5 s' goes to step 9, and the procedure has 2 steps");
}

TEST(MaccorProcedureCheck, LoopsWithoutAStartAnEndOrACountAreFound) {
  EXPECT_EQ(kinds(check_procedure(read(step(" Loop 1 ", "", "", end_entry("Loop Cnt", "=", "002", "3")) + kEnd))),
            std::vector{ProblemKind::kLoopWithoutDo});
  EXPECT_EQ(kinds(check_procedure(read(step("  Do 1  ", "", "", "") + kEnd))), std::vector{ProblemKind::kDoWithoutLoop});
  const auto no_count = check_procedure(
      read(step("  Do 2  ", "", "", "") + step("Rest", "", "", end_entry("StepTime", "=", "003", "5")) +
           step(" Loop 2 ", "", "", "") + kEnd));
  ASSERT_EQ(kinds(no_count), std::vector{ProblemKind::kLoopWithoutCount});
  EXPECT_NE(no_count[0].message.find("never exits"), std::string::npos);
}

TEST(MaccorProcedureCheck, AStepThatHoldsWhatItsOnlyEndWaitsForCannotEnd) {
  // A 1 A constant-current discharge with no voltage limit, ending only when
  // the current falls to 0.1 A: the current is held at 1 A.
  const auto held = check_procedure(read(step("Dischrge", "Current", "1.0", end_entry("Current", "&lt;=", "002", "0.1")) + kEnd));
  ASSERT_EQ(kinds(held), std::vector{ProblemKind::kCannotEnd});
  EXPECT_NE(held[0].message.find("cannot end"), std::string::npos) << held[0].message;
  // The same with a voltage limit is a CC-CV step whose current falls: it ends.
  EXPECT_TRUE(check_procedure(read(step("Dischrge", "Current", "1.0", end_entry("Current", "&lt;=", "002", "0.1"),
                                        "<Voltage>3.0</Voltage>") +
                                   kEnd))
                  .empty());
  // A rest with no end entry at all.
  EXPECT_EQ(kinds(check_procedure(read(step("Rest", "", "", "") + kEnd))), std::vector{ProblemKind::kCannotEnd});
}

TEST(MaccorProcedureCheck, AChargeWithNoVoltageOrTimeEndIsFound) {
  const auto problems = check_procedure(
      read(step("Charge", "Current", "1.0", end_entry("Ah", "&gt;=", "002", "1.2")) + kEnd));
  ASSERT_EQ(kinds(problems), std::vector{ProblemKind::kChargeWithoutVoltageOrTimeEnd});
  EXPECT_NE(problems[0].message.find("no voltage or time end"), std::string::npos);
}

TEST(MaccorProcedureCheck, ACurrentBeyondTheChannelsRangeIsFoundInAmperesOrCRates) {
  const ProcedureFile p = read(step("Dischrge", "Current", "12", end_entry("Voltage", "&lt;=", "003", "3")) +
                               step("Charge", "Current", "2C", end_entry("Voltage", "&gt;=", "003", "4.2")) + kEnd);
  const auto amps_only = check_procedure(p, {.max_current_a = 10.0});
  ASSERT_EQ(kinds(amps_only), std::vector{ProblemKind::kCurrentBeyondRange});  // 2C unknown without a capacity
  EXPECT_EQ(amps_only[0].message, "step 1: its current of 12 A is beyond the channel's 10 A");
  const auto with_capacity = check_procedure(p, {.max_current_a = 10.0, .capacity_ah = 6.0});
  ASSERT_EQ(with_capacity.size(), 2u);
  EXPECT_EQ(with_capacity[1].message, "step 2: its current of 2C (12 A) is beyond the channel's 10 A");
  EXPECT_TRUE(check_procedure(p, {.max_current_a = 20.0, .capacity_ah = 6.0}).empty());
}

TEST(MaccorProcedureCheck, AProcedureWithNoEndStepIsFound) {
  const auto problems = check_procedure(read(step("Rest", "", "", end_entry("StepTime", "=", "001", "5"))));
  ASSERT_EQ(kinds(problems), std::vector{ProblemKind::kNoEndStep});
  EXPECT_EQ(problems[0].step, 0);
}

TEST(MaccorProcedureCheck, TheTableNumbersEveryStepWithWhatEndsItAndWhereItGoes) {
  const ProcedureFile p = read(step("Charge", "Current", "0.5C", end_entry("Current", "&lt;=", "002", "0.05C") + kSafety,
                                    "<Voltage>4.2</Voltage>", "<ReportEntry><ReportType>StepTime</ReportType>"
                                                              "<Value>00:00:30</Value></ReportEntry>") +
                               step("Rest", "", "", end_entry("StepTime", "=", "003", "01:30:00")) +
                               step("Dischrge", "Current", "2.0", end_entry("Voltage", "&lt;=", "004", "3.0")) + kEnd);
  const std::string table = steps_table(p, check_procedure(p));
  EXPECT_NE(table.find("p.000: 4 steps (Maccor procedure, editor 1.5.7006.32043, format 11): ours"), std::string::npos)
      << table;
  EXPECT_NE(table.find("   1  Charge    charge at 0.5C, then 4.2 V (CC-CV)"), std::string::npos) << table;
  EXPECT_NE(table.find("current <= 0.05C"), std::string::npos) << table;
  EXPECT_NE(table.find("voltage >= 4.25 V"), std::string::npos) << table;
  EXPECT_NE(table.find("step 4 (end)"), std::string::npos) << table;
  EXPECT_NE(table.find("record every 30 s of StepTime"), std::string::npos) << table;
  EXPECT_NE(table.find("step time = 1 h 30 min"), std::string::npos) << table;
  EXPECT_NE(table.find("no problems found"), std::string::npos) << table;
}

}  // namespace
}  // namespace hilstand::maccor
