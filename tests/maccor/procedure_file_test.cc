// Maccor procedure files (maccor/procedure_file.h): the real ones labs
// publish, read from ../shared/data/real/procedures (skipped when absent,
// never copied here), each read completely; and small procedures of our own
// for the step types and end entries those files do not show, and for what
// is refused, named by file, line, step and field.

#include "maccor/procedure_file.h"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <filesystem>

#include "maccor/procedure_check.h"
#include "procedure_text.h"

namespace hilstand::maccor {
namespace {

namespace fs = std::filesystem;

fs::path real_procedures() { return fs::path(HILSTAND_SHARED_DATA_DIR) / "real" / "procedures"; }

std::string problems_of(const ReadProcedure& r) {
  std::string s;
  for (const auto& d : r.problems) s += d.format() + "\n";
  return s;
}

struct RealFile {
  const char* name;
  std::size_t steps;
};

TEST(MaccorProcedureFile, EveryRealProcedureIsReadCompletelyAndHasNoProblem) {
  if (!fs::is_directory(real_procedures())) {
    GTEST_SKIP() << real_procedures() << " absent (the public data in ../shared/data/real is not here)";
  }
  const RealFile files[] = {{"beep-EXP.000", 23},
                            {"beep-diagnosticV1.000", 72},
                            {"beep-diagnosticV2.000", 72},
                            {"beep-diagnosticV3.000", 96},
                            {"beep-drivingV1.000", 96}};
  for (const RealFile& f : files) {
    const ReadProcedure r = read_procedure((real_procedures() / f.name).string());
    ASSERT_TRUE(r.ok()) << f.name << "\n" << problems_of(r);
    EXPECT_EQ(r.procedure->steps.size(), f.steps) << f.name;
    EXPECT_EQ(r.procedure->editor_version, "1.5.7006.32043") << f.name;
    EXPECT_EQ(r.procedure->format_version, 11) << f.name;
    EXPECT_EQ(r.procedure->steps.back().type, StepType::kEnd) << f.name;
    const auto problems = check_procedure(*r.procedure);
    EXPECT_TRUE(problems.empty()) << f.name << ": " << (problems.empty() ? "" : problems.front().message);
  }
}

TEST(MaccorProcedureFile, TheRealExperimentIsReadStepByStepAsWritten) {
  const fs::path path = real_procedures() / "beep-EXP.000";
  if (!fs::exists(path)) GTEST_SKIP() << path << " absent (the public data in ../shared/data/real is not here)";
  const ReadProcedure r = read_procedure(path.string());
  ASSERT_TRUE(r.ok()) << problems_of(r);
  const auto& s = r.procedure->steps;
  // Step 1: a padded "  Rest  " that ends after 5 s, or on either safety voltage.
  EXPECT_EQ(s[0].type, StepType::kRest);
  ASSERT_EQ(s[0].ends.size(), 3u);
  EXPECT_EQ(s[0].ends[0].type, EndType::kStepTime);
  EXPECT_EQ(s[0].ends[0].value.value, 5.0);
  EXPECT_EQ(s[0].ends[0].goto_step, 2);
  EXPECT_EQ(s[0].ends[1].op, Operator::kGreaterOrEqual);  // &gt;= in the file
  EXPECT_EQ(s[0].ends[1].value.value, 4.25);
  EXPECT_TRUE(s[0].ends[1].channel_safety);
  EXPECT_EQ(s[0].ends[2].op, Operator::kLessOrEqual);
  ASSERT_EQ(s[0].reports.size(), 1u);
  EXPECT_EQ(s[0].reports[0].value.value, 30.0);
  // Step 6: a 2C constant-current charge held at 4.2 V, to 0.5C.
  EXPECT_EQ(s[5].type, StepType::kCharge);
  EXPECT_EQ(s[5].mode, StepMode::kCurrent);
  ASSERT_TRUE(s[5].value && s[5].voltage_limit);
  EXPECT_TRUE(s[5].value->c_rate);
  EXPECT_EQ(s[5].value->value, 2.0);
  EXPECT_EQ(s[5].voltage_limit->value, 4.2);
  EXPECT_EQ(s[5].ends[0].type, EndType::kCurrent);
  EXPECT_TRUE(s[5].ends[0].value.c_rate);
  EXPECT_EQ(s[5].ends[0].value.value, 0.5);
  // Loops: Do 2, Do 1 ... Loop 1 (30 passes, then step 10) ... Loop 2 (20 passes).
  EXPECT_EQ(s[3].type, StepType::kDo);
  EXPECT_EQ(s[3].level, 2);
  EXPECT_EQ(s[8].type, StepType::kLoop);
  EXPECT_EQ(s[8].level, 1);
  ASSERT_EQ(s[8].ends.size(), 1u);
  EXPECT_EQ(s[8].ends[0].type, EndType::kLoopCount);
  EXPECT_EQ(s[8].ends[0].value.value, 30.0);
  EXPECT_EQ(s[8].ends[0].goto_step, 10);
  // Step 12: a charge whose current is a formula of the step time.
  EXPECT_EQ(s[11].type, StepType::kChargeFunction);
  EXPECT_EQ(s[11].formula, "0|4*CRATE*(STIME/3600)");
  // Step 13: a constant-voltage charge.
  EXPECT_EQ(s[12].mode, StepMode::kVoltage);
  EXPECT_EQ(s[12].value->value, 3.6);
  EXPECT_FALSE(s[12].value->c_rate);
}

TEST(MaccorProcedureFile, TheRealDriveCyclePlaysItsWaveformAndReportsEveryTenMilliseconds) {
  const fs::path path = real_procedures() / "beep-drivingV1.000";
  if (!fs::exists(path)) GTEST_SKIP() << path << " absent (the public data in ../shared/data/real is not here)";
  const ReadProcedure r = read_procedure(path.string());
  ASSERT_TRUE(r.ok()) << problems_of(r);
  int fastwaves = 0;
  bool ten_ms = false;
  for (const Step& s : r.procedure->steps) {
    if (s.type == StepType::kFastWave) {
      ++fastwaves;
      EXPECT_EQ(s.waveform, "LA4_8rep_lim");
    }
    for (const ReportEntry& e : s.reports) ten_ms = ten_ms || (e.value_text == "::.01" && e.value.value == 0.01);
  }
  EXPECT_EQ(fastwaves, 2);
  EXPECT_TRUE(ten_ms) << "the editor writes 10 ms as ::.01";
}

TEST(MaccorProcedureFile, OurOwnProcedureShowsWhatTheRealFilesDoNot) {
  const std::string text = procedure(
      step("Dischrge", "Power   ", "12.5", end_entry("Wh", "&gt;=", "002", "3.5") + end_entry("TestTime", "&gt;=", "007", "1:00:00")) +
      step("Dischrge", "Resistance", "2", end_entry("Ah", "&gt;=", "003", "0.25C") + end_entry("dV/dt", "&lt;", "003", "0.001")) +
      step("Dis Func", "Current ", "0|CRATE", end_entry("Voltage ", "&lt;", "004", "3.0")) +
      step("  Do 3  ", "        ", "", "") +
      step("  Rest  ", "        ", "", end_entry("StepTime", " = ", "006", "90")) +
      step(" Loop 3 ", "        ", "", end_entry("Loop Cnt", " = ", "007", "4")) +
      step("  End   ", "        ", "", ""));
  const ReadProcedure r = parse_procedure("ours.000", text);
  ASSERT_TRUE(r.ok()) << problems_of(r);
  const auto& s = r.procedure->steps;
  ASSERT_EQ(s.size(), 7u);
  EXPECT_EQ(r.procedure->description, "ours");
  EXPECT_EQ(s[0].mode, StepMode::kPower);
  EXPECT_EQ(s[0].value->value, 12.5);
  EXPECT_EQ(s[0].ends[0].type, EndType::kEnergy);
  EXPECT_EQ(s[0].ends[1].type, EndType::kTestTime);
  EXPECT_EQ(s[0].ends[1].value.value, 3600.0);
  EXPECT_EQ(s[1].mode, StepMode::kResistance);
  EXPECT_EQ(s[1].ends[0].type, EndType::kCapacity);
  EXPECT_TRUE(s[1].ends[0].value.c_rate);
  EXPECT_EQ(s[1].ends[1].type, EndType::kDvDt);
  EXPECT_EQ(s[1].ends[1].op, Operator::kLess);
  EXPECT_EQ(s[2].type, StepType::kDischargeFunction);
  EXPECT_EQ(s[3].level, 3);
  EXPECT_EQ(s[4].ends[0].value.value, 90.0);  // a time in plain seconds
  EXPECT_EQ(s[5].ends[0].value.value, 4.0);
  EXPECT_TRUE(check_procedure(*r.procedure).empty());
  EXPECT_EQ(describe_action(s[0]), "discharge at 12.5 W");
  EXPECT_EQ(describe_action(s[1]), "discharge through 2 ohm");
  EXPECT_EQ(describe_end(s[0].ends[1]), "test time >= 1 h");
}

TEST(MaccorProcedureFile, WhatIsNotReadIsRefusedNamingTheLineTheStepAndTheField) {
  struct Case {
    std::string steps;
    std::string expected;
  };
  const Case cases[] = {
      {step("Pause", "", "", ""), "step 1, StepType: 'Pause' is not a step type hilstand reads"},
      {step(" Do 4 ", "", "", ""), "step 1, StepType: 'Do 4' is not a step type"},
      {step("Charge", "Current", "", end_entry("Voltage", "&gt;=", "002", "4.2")), "step 1, StepValue: a Charge step needs the Current it sets"},
      {step("Charge", "Curent", "1", ""), "step 1, StepMode: 'Curent' is not a mode"},
      {step("Charge", "Current", "1.5x", ""), "step 1, StepValue: '1.5x' is not a number (or a C-rate such as 0.5C)"},
      {step("Rest", "", "", end_entry("StepTme", "=", "002", "1")), "step 1, EndEntry/EndType: 'StepTme' is not an end type"},
      {step("Rest", "", "", end_entry("StepTime", "=&gt;", "002", "1")), "step 1, EndEntry/Oper: '=>' is not an operator"},
      {step("Rest", "", "", end_entry("StepTime", "=", "two", "1")), "step 1, EndEntry/Step: 'two' is not a step number"},
      {step("Rest", "", "", end_entry("StepTime", "=", "002", "1:xx")), "step 1, EndEntry/Value: '1:xx' is not a time"},
      {step("Rest", "", "", end_entry("Loop Cnt", "=", "002", "0")), "loop count '0' is not a whole number from 1 to"},
      {step("Rest", "", "", end_entry("Loop Cnt", "=", "002", "1e55")), "loop count '1e55' is not a whole number from 1"},
      {step("Rest", "Current", "1", ""), "step 1, StepMode/StepValue: a Rest step sets nothing"},
      {step("Charge", "Current", "1", "", "<Temperature>40</Temperature>"), "step 1, Limits: <Temperature> is not a limit"},
      {"<TestStep><StepType>Rest</StepType><Extra/></TestStep>", "step 1, Extra: <Extra> is not a field of a step"},
  };
  for (const Case& c : cases) {
    const ReadProcedure r = parse_procedure("bad.000", procedure(c.steps + step("End", "", "", "")));
    ASSERT_FALSE(r.ok()) << c.expected;
    EXPECT_FALSE(r.procedure);
    const std::string all = problems_of(r);
    EXPECT_NE(all.find(c.expected), std::string::npos) << "expected: " << c.expected << "\ngot: " << all;
    EXPECT_TRUE(all.starts_with("bad.000:")) << all;
    EXPECT_GE(r.problems.front().line, 10) << all;  // the line of the step, past the header
  }
}

TEST(MaccorProcedureFile, AFileThatIsNotAProcedureIsRefusedSayingWhatItIs) {
  ReadProcedure r = parse_procedure("x.000", "<?xml version=\"1.0\"?><Waveform/>");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.problems[0].message.find("root element is <Waveform>"), std::string::npos);
  r = parse_procedure("x.000", "<MaccorTestProcedure><ProcSteps><TestStep></ProcSteps>");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.problems[0].message.find("not well-formed XML"), std::string::npos);
  EXPECT_EQ(r.problems[0].line, 1);
  r = parse_procedure("x.000", "<MaccorTestProcedure><ProcSteps/></MaccorTestProcedure>");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.problems[0].message.find("holds no <TestStep>"), std::string::npos);
  r = read_procedure("/no/such/file.000");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.problems[0].message.find("cannot open"), std::string::npos);
  EXPECT_TRUE(looks_like_procedure(procedure("")));
  EXPECT_FALSE(looks_like_procedure("[experiment]\nname = \"x\"\n"));
}

TEST(MaccorProcedureFile, DurationsAreReadAsTheEditorWritesThem) {
  EXPECT_EQ(parse_duration("00:00:05"), 5.0);
  EXPECT_EQ(parse_duration("00:15:00"), 900.0);
  EXPECT_EQ(parse_duration("1:02:03.5"), 3723.5);
  EXPECT_EQ(parse_duration("::.01"), 0.01);
  EXPECT_EQ(parse_duration("02:30"), 150.0);
  EXPECT_EQ(parse_duration(" 90 "), 90.0);
  EXPECT_FALSE(parse_duration(""));
  EXPECT_FALSE(parse_duration("1:2:3:4"));
  EXPECT_FALSE(parse_duration("1.5:00"));
  EXPECT_FALSE(parse_duration("-5"));
  EXPECT_FALSE(parse_duration("five"));
}

}  // namespace
}  // namespace hilstand::maccor
