// The shadow of a procedure (maccor/shadow.h) beside a cycler running it: fed
// at 10 Hz the readings of a run that does what the procedure says, it finds
// nothing, loops included; fed a run that ignores an end entry, it finds the
// step that went on past its end; fed step changes no end explains, or that
// go to the wrong step, it says which.

#include "maccor/shadow.h"

#include <gtest/gtest.h>

#include "maccor/execution.h"
#include "linear_cell.h"
#include "procedure_text.h"

namespace hilstand::maccor {
namespace {

// A cycle in a loop: discharge to 3.6 V, rest, CC-CV charge, twice; safety ends to the End.
const std::string kSafety = end_entry("Voltage", "&lt;=", "007", "3.2");
const ProcedureFile kCycle =
    read(step("  Do 1  ", "", "", "") +
         step("Dischrge", "Current", "1.0", end_entry("Voltage", "&lt;=", "003", "3.6") +
                                               end_entry("StepTime", "&gt;=", "003", "02:00:00") + kSafety) +
         step("  Rest  ", "", "", end_entry("StepTime", "=", "004", "00:05:00")) +
         step(" Charge ", "Current", "1.0", end_entry("Current", "&lt;=", "005", "0.1") + kSafety,
              "<Voltage>4.1</Voltage>") +
         step("AdvCycle", "", "", "") + step(" Loop 1 ", "", "", end_entry("Loop Cnt", "=", "007", "2")) +
         step("  End   ", "", "", ""));

// Runs `p` on a cell at 0.1 s, feeding the shadow every reading; the disagreements.
std::vector<Disagreement> watch(const ProcedureFile& p, ExecutionOptions o) {
  o.capacity_ah = 1;
  LinearCell cell(1.0);
  ProcedureRun run(p, o, cell.voltage());
  ShadowOptions so;
  so.capacity_ah = 1;
  ProcedureShadow shadow(p, so);
  std::vector<Disagreement> found;
  double capacity = 0;
  int step = run.step();
  while (!run.finished()) {
    const double i = run.current(cell, o.dt_s);
    cell.advance(i, o.dt_s);
    run.after_tick(o.dt_s, cell.voltage(), i, cell.soc());
    capacity = run.step() == step ? capacity + std::abs(i) * o.dt_s / 3600.0 : 0.0;
    step = run.step();
    const CyclerReading r{run.test_time_s(), run.step_time_s(), run.step(), cell.voltage(), i, capacity};
    for (auto& d : shadow.observe(r)) found.push_back(std::move(d));
  }
  EXPECT_TRUE(run.result().reached_end) << run.result().stopped;
  return found;
}

TEST(MaccorShadow, ARunThatDoesWhatTheProcedureSaysShowsNoDisagreementLoopsIncluded) {
  const auto found = watch(kCycle, {});
  EXPECT_TRUE(found.empty()) << found.front().message;
}

TEST(MaccorShadow, ACyclerThatIgnoresAVoltageEndIsCaughtGoingOnPastIt) {
  ExecutionOptions o;
  o.ignored_ends = {{2, 0}};  // the discharge's "voltage <= 3.6 V"
  const auto found = watch(kCycle, o);
  ASSERT_FALSE(found.empty());
  EXPECT_EQ(found.front().kind, DisagreementKind::kOverranEnd);
  EXPECT_EQ(found.front().step, 2);
  EXPECT_NE(found.front().message.find("went on past its end 'voltage <= 3.6 V'"), std::string::npos)
      << found.front().message;
  // Reported once per pass through the step, not at every reading: the safety end then ends it, consistently.
  for (const auto& d : found) EXPECT_EQ(d.kind, DisagreementKind::kOverranEnd) << d.message;
  EXPECT_EQ(found.size(), 1u);
}

TEST(MaccorShadow, AStepChangeNoEndExplainsIsFound) {
  const ProcedureFile p = read(step("  Rest  ", "", "", end_entry("StepTime", "=", "002", "00:01:00")) +
                               step("Dischrge", "Current", "1", end_entry("Voltage", "&lt;=", "003", "3.0")) +
                               step("  End   ", "", "", ""));
  ProcedureShadow shadow(p, {});
  EXPECT_TRUE(shadow.observe({0.1, 0.1, 1, 4.2, 0, 0}).empty());
  EXPECT_TRUE(shadow.observe({10.0, 10.0, 1, 4.2, 0, 0}).empty());
  const auto found = shadow.observe({10.1, 0.0, 2, 4.1, 1.0, 0});  // after 10 s of a 60 s rest
  ASSERT_EQ(found.size(), 1u);
  EXPECT_EQ(found[0].kind, DisagreementKind::kNoEndCouldHaveFired);
  EXPECT_NE(found[0].message.find("none of its end entries could have fired"), std::string::npos) << found[0].message;
  EXPECT_EQ(shadow.expected_step(), 2);  // it follows the cycler on
}

TEST(MaccorShadow, AStepChangeToAnotherStepThanTheGotoIsFound) {
  const ProcedureFile p = read(step("  Rest  ", "", "", end_entry("StepTime", "=", "002", "00:01:00")) +
                               step("  Rest  ", "", "", end_entry("StepTime", "=", "003", "00:01:00")) +
                               step("  Rest  ", "", "", end_entry("StepTime", "=", "004", "00:01:00")) +
                               step("  End   ", "", "", ""));
  ProcedureShadow shadow(p, {});
  EXPECT_TRUE(shadow.observe({59.9, 59.9, 1, 4.0, 0, 0}).empty());
  const auto found = shadow.observe({60.0, 0.0, 3, 4.0, 0, 0});
  ASSERT_EQ(found.size(), 1u);
  EXPECT_EQ(found[0].kind, DisagreementKind::kWrongNextStep);
  EXPECT_EQ(found[0].next_step, 3);
  EXPECT_NE(found[0].message.find("(to step 2)"), std::string::npos) << found[0].message;
}

}  // namespace
}  // namespace hilstand::maccor
