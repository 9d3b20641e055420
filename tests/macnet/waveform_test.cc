// The waveform file and procedure (macnet/waveform.h) on text: what hilstand
// writes is what the simulated cycler plays, and what a cycler would refuse
// is said before anything is sent.

#include "macnet/waveform.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace hilstand::macnet {
namespace {

using ::testing::HasSubstr;

WaveformEnds ends() {
  WaveformEnds e;
  e.discharge_end_v = 34.0;
  e.charge_end_v = 42.5;
  e.discharge_limit_v = 33.0;
  e.charge_limit_v = 42.5;
  return e;
}

TEST(WaveformRows, ConstantStretchesAreOneRowAndTheStateGivesTheDirection) {
  const auto rows = waveform_rows({0, 0, 20, 20, 20, -5, 0}, 0.1, ends());
  ASSERT_EQ(rows.size(), 4u);
  EXPECT_EQ(rows[0].state, 'R');
  EXPECT_NEAR(rows[0].duration_s, 0.2, 1e-12);
  EXPECT_EQ(rows[1].state, 'D');
  EXPECT_DOUBLE_EQ(rows[1].value, 20);
  EXPECT_NEAR(rows[1].duration_s, 0.3, 1e-12);
  EXPECT_EQ(rows[1].end_operation, "<=");
  EXPECT_DOUBLE_EQ(rows[1].end_value, 34.0);
  EXPECT_EQ(rows[2].state, 'C');
  EXPECT_DOUBLE_EQ(rows[2].value, 5);  // always positive on the wire
  EXPECT_DOUBLE_EQ(rows[2].current_a(30.0), -5);
  EXPECT_EQ(rows[2].end_operation, ">=");
  EXPECT_DOUBLE_EQ(rows[2].end_value, 42.5);
  // A rest row still ends at the cut-off.
  EXPECT_EQ(rows[3].end_operation, "<=");
  EXPECT_NEAR(waveform_duration_s(rows), 0.7, 1e-12);
}

TEST(WaveformFile, IsTabSeparatedWithCrlfAndReadsBackRowForRow) {
  const auto rows = waveform_rows({0, 12.5, 12.5, 3.25}, 0.1, ends());
  const std::string text = format_waveform(rows);
  EXPECT_EQ(text.substr(0, text.find('\n') + 1), "R\tI\t0\tV\t33\t0.1\tV\t<=\t34\tT\t0.1\tA\r\n");
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 3);
  EXPECT_EQ(std::count(text.begin(), text.end(), '\r'), 3);
  const ParsedWaveform back = parse_waveform(text);
  ASSERT_TRUE(back.ok()) << back.errors.front();
  ASSERT_EQ(back.rows.size(), rows.size());
  for (std::size_t k = 0; k < rows.size(); ++k) {
    EXPECT_EQ(back.rows[k].state, rows[k].state);
    EXPECT_NEAR(back.rows[k].value, rows[k].value, 1e-4);
    EXPECT_NEAR(back.rows[k].duration_s, rows[k].duration_s, 1e-9);
    EXPECT_EQ(back.rows[k].end_operation, rows[k].end_operation);
  }
}

TEST(WaveformFile, ABadRowIsNamedByItsLine) {
  const ParsedWaveform w = parse_waveform("D\tI\t1.0\tV\t33\t0.10\tV\t<=\t34\tT\t0.1\tA\r\n"
                                          "D\tI\tlots\tV\t33\t0.10\tV\t<=\t34\tT\t0.1\tA\r\n"
                                          "X\tI\t1.0\tV\t33\t0.10\tV\t<=\t34\tT\t0.1\tA\r\n"
                                          "D\tI\t1.0\tV\t33\r\n");
  ASSERT_EQ(w.errors.size(), 3u);
  EXPECT_THAT(w.errors[0], HasSubstr("line 2, field 3 (value): \"lots\" is not a number"));
  EXPECT_THAT(w.errors[1], HasSubstr("line 3, field 1 (state): \"X\""));
  EXPECT_THAT(w.errors[2], HasSubstr("line 4: 5 tab-separated fields, 12 expected"));
}

TEST(WaveformLimitsCheck, SaysWhatTheCyclerWouldRefuse) {
  WaveformLimits limits;
  limits.max_rows = 2;
  limits.max_current_a = 50;
  const auto rows = waveform_rows({1, 2, 80}, 0.1, ends());
  const auto problems = check_waveform(rows, "a-name-far-too-long-for-the-tester", limits);
  ASSERT_EQ(problems.size(), 3u);
  EXPECT_THAT(problems[0], HasSubstr("1 to 24"));
  EXPECT_THAT(problems[1], HasSubstr("3 rows; the cycler takes at most 2"));
  EXPECT_THAT(problems[2], HasSubstr("row 3: 80.000 A is outside the channel's range 0..50 A"));
  EXPECT_TRUE(check_waveform(waveform_rows({1, 2}, 0.1, ends()), "HS0123", limits).empty());
}

TEST(WaveformProcedure, NamesItsWaveformInAFastWaveStep) {
  const std::string name = waveform_name(format_waveform(waveform_rows({1, 2}, 0.1, ends())));
  EXPECT_EQ(name.size(), 18u);
  EXPECT_EQ(name.substr(0, 2), "HS");
  // The name follows the content: another profile, another name.
  EXPECT_NE(name, waveform_name(format_waveform(waveform_rows({1, 3}, 0.1, ends()))));
  const std::string proc = format_procedure(name);
  EXPECT_THAT(proc, HasSubstr("<StepType>FastWave</StepType>"));
  EXPECT_EQ(procedure_waveform(proc), name);
  EXPECT_EQ(procedure_waveform("<MaccorTestProcedure><StepType>Rest</StepType></MaccorTestProcedure>"), "");
}

}  // namespace
}  // namespace hilstand::macnet
