// A Maccor procedure executed step by step (maccor/execution.h) on a cell
// whose answers can be worked out by hand: an open-circuit voltage linear in
// SOC behind a series resistance. End times are checked against the
// closed-form ones, a CC-CV charge against its limit, loops against their
// counts, reports against their intervals. The battery model's own runs are
// tests/cli/procedure_cli_test.cc (hilstand simulate --procedure).

#include "maccor/execution.h"

#include <gtest/gtest.h>

#include <cmath>

#include "linear_cell.h"
#include "procedure_text.h"

namespace hilstand::maccor {
namespace {

ExecutionOptions options() {
  ExecutionOptions o;
  o.dt_s = 0.1;
  o.capacity_ah = LinearCell::kCapacityAh;
  return o;
}

const std::string kEnd = step("End", "", "", "");

TEST(MaccorExecution, AConstantCurrentDischargeEndsWhenItsVoltageEndHoldsAtTheWorkedOutTime) {
  // 1 A from SOC 1: V = 4.2 - 1.2 t/3600 - 0.05, down to 3.6 V at t = 0.55 h = 1650 s.
  const ProcedureFile p = read(step("Dischrge", "Current", "1.0", end_entry("Voltage", "&lt;=", "002", "3.6")) + kEnd);
  LinearCell cell(1.0);
  const Execution run = execute(p, cell, options());
  ASSERT_TRUE(run.reached_end) << run.stopped;
  ASSERT_EQ(run.steps.size(), 1u);
  EXPECT_NEAR(run.steps[0].end_s, 1650.0, 0.11);
  EXPECT_EQ(run.steps[0].ended_by, "voltage <= 3.6 V");
  EXPECT_EQ(run.steps[0].next_step, 2);
  EXPECT_NEAR(run.steps[0].charge_ah, 1650.0 / 3600.0, 1e-3);
  EXPECT_NEAR(run.final_soc, 1.0 - 1650.0 / 3600.0, 1e-3);
  EXPECT_NEAR(run.duration_s, 1650.0, 0.11);
  EXPECT_TRUE(run.never_ran.empty());
  EXPECT_TRUE(run.ends_never_fired.empty());
}

TEST(MaccorExecution, ACcCvChargeHoldsItsVoltageLimitWhileTheCurrentFallsToItsEnd) {
  // 1C to 4.1 V, held there until the current falls to 0.05C.
  const ProcedureFile p = read(step("Charge", "Current", "1C", end_entry("Current", "&lt;=", "002", "0.05C") +
                                                                     end_entry("StepTime", "&gt;=", "002", "05:00:00"),
                                    "<Voltage>4.1</Voltage>",
                                    "<ReportEntry><ReportType>StepTime</ReportType><Value>00:01:00</Value></ReportEntry>") +
                               kEnd);
  LinearCell cell(0.5);
  const Execution run = execute(p, cell, options());
  ASSERT_TRUE(run.reached_end) << run.stopped;
  EXPECT_EQ(run.steps[0].ended_by, "current <= 0.05C");
  double highest = 0;
  bool held = false;
  for (const RecordRow& r : run.records) {
    highest = std::max(highest, r.voltage_v);
    held = held || (std::abs(r.voltage_v - 4.1) < 1e-6 && r.current_a > -0.9);
  }
  EXPECT_LE(highest, 4.1 + 1e-6) << "the voltage limit was passed";
  EXPECT_TRUE(held) << "the constant-voltage phase never came";
  EXPECT_NEAR(std::abs(run.records.back().current_a), 0.05, 0.01);
  // At 4.1 V and 0.05 A into R: OCV 4.1 - 0.05 * 0.05, SOC (4.0975 - 3) / 1.2.
  EXPECT_NEAR(run.final_soc, (4.1 - 0.05 * 0.05 - 3.0) / 1.2, 2e-3);
}

TEST(MaccorExecution, LoopsRunTheirPassesAndCyclesCountUp) {
  const ProcedureFile p = read(step("  Do 1  ", "", "", "") +
                               step("  Rest  ", "", "", end_entry("StepTime", "=", "003", "00:00:10")) +
                               step("AdvCycle", "", "", "") +
                               step(" Loop 1 ", "", "", end_entry("Loop Cnt", "=", "005", "3")) + kEnd);
  LinearCell cell(0.8);
  const Execution run = execute(p, cell, options());
  ASSERT_TRUE(run.reached_end) << run.stopped;
  ASSERT_EQ(run.steps.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(run.steps[static_cast<std::size_t>(k)].step, 2);
    EXPECT_EQ(run.steps[static_cast<std::size_t>(k)].cycle, k);
  }
  EXPECT_NEAR(run.duration_s, 30.0, 1e-6);
  EXPECT_NEAR(run.final_soc, 0.8, 1e-12);  // a rest moves no charge
}

TEST(MaccorExecution, ReportsWriteARecordEachIntervalAndAtTheStepsStartAndEnd) {
  const ProcedureFile p = read(step("  Rest  ", "", "", end_entry("StepTime", "=", "002", "95"), "",
                                    "<ReportEntry><ReportType>StepTime</ReportType><Value>00:00:30</Value></ReportEntry>") +
                               kEnd);
  LinearCell cell(0.5);
  const Execution run = execute(p, cell, options());
  std::vector<double> times;
  for (const RecordRow& r : run.records) times.push_back(std::round(r.step_time_s * 10) / 10);
  EXPECT_EQ(times, (std::vector<double>{0, 30, 60, 90, 95}));
}

TEST(MaccorExecution, WhatNeverRanAndWhatNeverFiredIsReported) {
  // Step 1 ends on its time (the voltage end never fires), and goes past step 2 to the End.
  const ProcedureFile p = read(step("  Rest  ", "", "", end_entry("Voltage", "&lt;=", "003", "1.0") +
                                                           end_entry("StepTime", "=", "003", "5")) +
                               step("Dischrge", "Current", "1", end_entry("StepTime", "=", "003", "5")) + kEnd);
  LinearCell cell(0.5);
  const Execution run = execute(p, cell, options());
  ASSERT_TRUE(run.reached_end);
  EXPECT_EQ(run.never_ran, std::vector<int>{2});
  ASSERT_EQ(run.ends_never_fired.size(), 1u);
  EXPECT_EQ(run.ends_never_fired[0].step, 1);
  EXPECT_EQ(run.ends_never_fired[0].entry, 0u);
}

TEST(MaccorExecution, ARunThatCannotFinishStopsSayingWhy) {
  ExecutionOptions o = options();
  o.max_test_time_s = 60;
  LinearCell cell(0.5);
  Execution run = execute(read(step("  Rest  ", "", "", end_entry("Voltage", "&lt;=", "002", "1.0")) + kEnd), cell, o);
  EXPECT_FALSE(run.reached_end);
  EXPECT_NE(run.stopped.find("test time limit"), std::string::npos) << run.stopped;
  EXPECT_NEAR(run.duration_s, 60.0, 0.11);

  // A discharge whose only end never comes drains the cell past the model's range: stopped, not run on.
  LinearCell drained(0.01);
  run = execute(read(step("Dischrge", "Current", "1", end_entry("Voltage", "&lt;=", "002", "1.0")) + kEnd), drained,
                options());
  EXPECT_FALSE(run.reached_end);
  EXPECT_NE(run.stopped.find("left the model's range"), std::string::npos) << run.stopped;

  LinearCell cell2(0.5);
  run = execute(read(step("  Rest  ", "", "", end_entry("StepTime", "=", "007", "1")) + kEnd), cell2, options());
  EXPECT_FALSE(run.reached_end);
  EXPECT_NE(run.stopped.find("went to step 7"), std::string::npos) << run.stopped;
}

TEST(MaccorExecution, WhatCannotBeExecutedIsRefusedBeforeTheFirstTick) {
  const ProcedureFile formula = read(step("Chg Func", "Current", "0|CRATE", end_entry("Voltage", "&gt;=", "002", "4.2")) + kEnd);
  ASSERT_EQ(unsupported(formula, options()).size(), 1u);
  EXPECT_NE(unsupported(formula, options())[0].find("formula step is not executed"), std::string::npos);
  LinearCell cell(0.5);
  EXPECT_THROW(execute(formula, cell, options()), std::invalid_argument);

  const ProcedureFile c_rate = read(step("Dischrge", "Current", "0.5C", end_entry("Voltage", "&lt;=", "002", "3")) + kEnd);
  ExecutionOptions no_capacity = options();
  no_capacity.capacity_ah = 0;
  ASSERT_EQ(unsupported(c_rate, no_capacity).size(), 1u);
  EXPECT_NE(unsupported(c_rate, no_capacity)[0].find("need the cell's capacity"), std::string::npos);
  EXPECT_TRUE(unsupported(c_rate, options()).empty());
}

}  // namespace
}  // namespace hilstand::maccor
