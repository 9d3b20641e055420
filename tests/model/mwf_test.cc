// The Maccor waveform reader and writer (model/mwf.h): the real file from a
// public repository read row for row, every field hilstand cannot honour
// refused by line and field, and writer and reader agreeing on any rows.

#include "model/mwf.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <random>

#include "common/input_file.h"

namespace hilstand::mwf {
namespace {

using ::testing::HasSubstr;

// TRI-AMDD/beep's US06 drive cycle as a current waveform (../shared/data/real/SOURCES.md).
const std::string kUs06 =
    std::string(HILSTAND_SOURCE_DIR) + "/../shared/data/real/waveforms/beep-US06_reference_custom_settings.mwf";

TEST(MwfRealFile, TheUs06WaveformReadsEveryRowWithItsLimitsAndEnds) {
  if (!std::filesystem::exists(kUs06)) GTEST_SKIP() << "the public data is not here: " << kUs06;
  const std::string text = read_file_bytes(kUs06);
  ASSERT_NE(text.find("\r\n"), std::string::npos);  // CRLF, as the file has it
  const ParsedWaveform w = parse_waveform(text);
  ASSERT_TRUE(w.ok()) << w.errors.front();
  ASSERT_EQ(w.rows.size(), 560u);
  EXPECT_NEAR(waveform_duration_s(w.rows), 600.0, 1e-9);
  // Line 1: "D I 0 P 3 6.0000 V <= 3.000000 T 10.00000 A", read by hand.
  const WaveformRow& first = w.rows.front();
  EXPECT_EQ(first.state, 'D');
  EXPECT_EQ(first.control, 'I');
  EXPECT_EQ(first.value, 0.0);
  EXPECT_EQ(first.limit_mode, 'P');
  EXPECT_EQ(first.limit_value, 3.0);
  EXPECT_EQ(first.duration_s, 6.0);
  EXPECT_EQ(first.end_mode, 'V');
  EXPECT_EQ(first.end_operation, "<=");
  EXPECT_EQ(first.end_value, 3.0);
  EXPECT_EQ(first.report_value, 10.0);
  // Line 20: "C I 0.069235 R 2 1.0000 V >= 4.199999 T 10.00000 A".
  const WaveformRow& charge = w.rows[19];
  EXPECT_EQ(charge.state, 'C');
  EXPECT_EQ(charge.value, 0.069235);
  EXPECT_EQ(charge.limit_mode, 'R');
  EXPECT_EQ(charge.end_operation, ">=");
  EXPECT_EQ(charge.end_value, 4.199999);
  EXPECT_DOUBLE_EQ(charge.current_a(3.8), -0.069235);
  // Line 8: 0.536135 A of discharge under its 3 W limit at 3.8 V.
  EXPECT_DOUBLE_EQ(w.rows[7].current_a(3.8), 0.536135);
  std::size_t charges = 0;
  for (const auto& r : w.rows) charges += r.state == 'C';
  EXPECT_EQ(charges, 136u);
  // Read, written and read again: the same rows.
  EXPECT_EQ(parse_waveform(format_waveform(w.rows)).rows, w.rows);
}

TEST(MwfRows, PowerRowsEmptyFieldsAndEachLimitGiveTheCurrentAtAVoltage) {
  const ParsedWaveform w = parse_waveform(
      "D\tP\t12\t_\t_\t2\tV\t<=\t3\t_\t_\t_\r\n"  // constant power, no limit, no report, no range
      "C\tP\t8\t\t\t1\t\t\t\tT\t10\tA\n"          // empty fields left blank, an LF line
      "D\tI\t5\tP\t20\t1\tV\t<=\t3\tT\t1\t2\r\n"
      "D\tI\t5\tR\t2\t1\tV\t<=\t3\tT\t1\tA\r\n"
      "C\tP\t40\tI\t3\t1\tV\t>=\t4.2\tT\t1\tA\r\n"
      "R\tI\t0\t_\t_\t0.5\t_\t_\t_\tT\t1\tA\r\n");
  ASSERT_TRUE(w.ok()) << w.errors.front();
  ASSERT_EQ(w.rows.size(), 6u);
  EXPECT_DOUBLE_EQ(w.rows[0].current_a(4.0), 3.0);    // 12 W / 4 V
  EXPECT_EQ(w.rows[0].limit_mode, kEmpty);
  EXPECT_EQ(w.rows[0].report_mode, kEmpty);
  EXPECT_EQ(w.rows[0].range, kEmpty);
  EXPECT_DOUBLE_EQ(w.rows[1].current_a(4.0), -2.0);   // charge at 8 W
  EXPECT_EQ(w.rows[1].end_mode, kEmpty);
  EXPECT_DOUBLE_EQ(w.rows[2].current_a(5.0), 4.0);    // 5 A held to 20 W at 5 V
  EXPECT_DOUBLE_EQ(w.rows[2].current_a(3.0), 5.0);    // 15 W: the limit does not bind
  EXPECT_DOUBLE_EQ(w.rows[3].current_a(4.0), 2.0);    // at least 2 ohm: at most 4 V / 2 ohm
  EXPECT_DOUBLE_EQ(w.rows[4].current_a(4.0), -3.0);   // 10 A asked, 3 A allowed
  EXPECT_DOUBLE_EQ(w.rows[5].current_a(4.0), 0.0);
  EXPECT_DOUBLE_EQ(w.rows[0].current_a(0.0), 0.0);    // no power from a string at 0 V
  const std::string text = format_waveform(w.rows);
  EXPECT_EQ(text.substr(0, text.find('\n') + 1), "D\tP\t12\t_\t_\t2\tV\t<=\t3\t_\t_\t_\r\n");
}

TEST(MwfRows, WhatCannotBeHonouredIsRefusedNamingTheLineAndField) {
  const ParsedWaveform w = parse_waveform(
      "D\tV\t3.9\t_\t_\t1\tV\t<=\t3\tT\t1\tA\r\n"       // 1: constant-voltage control
      "D\tI\t1\t_\t_\t1\tT\t>=\t30\tT\t1\tA\r\n"        // 2: an end on time
      "D\tI\t1\tV\t3.2\t1\tV\t<=\t3\tT\t1\tA\r\n"       // 3: a voltage hold before the end
      "R\tI\t2\t_\t_\t1\t_\t_\t_\tT\t1\tA\r\n"          // 4: a rest that draws current
      "D\tI\t1\tP\t_\t1\tV\t<=\t3\tT\t1\tA\r\n"         // 5: a limit mode without a value
      "D\tI\t1\t_\t_\t0\tV\t<=\t3\tT\t1\tA\r\n"         // 6: no duration
      "D\tI\t-1\t_\t_\t1\tV\t=\t3\tT\t1\tA\r\n"         // 7: two problems
      "\r\n"
      "D\tI\t1\t_\t_\t1\tV\t<=\t3\tT\t1\tA\tx\r\n"      // 9: 13 fields
      "D\tI\t1\tV\t2.5\t1\tV\t<=\t3\tT\t1\tA\r\n");     // 10: the end comes first: taken
  ASSERT_EQ(w.rows.size(), 1u);
  ASSERT_EQ(w.errors.size(), 9u);
  EXPECT_THAT(w.errors[0], HasSubstr("line 1, field 2 (control mode): \"V\" control is not played here"));
  EXPECT_THAT(w.errors[1], HasSubstr("line 2, field 7 (end mode): \"T\" end condition is not played here"));
  EXPECT_THAT(w.errors[2], HasSubstr("line 3, field 5 (limit value): a discharge row held at a voltage limit of 3.2 V"));
  EXPECT_THAT(w.errors[3], HasSubstr("line 4, field 3 (value): a rest row (R) carries no current"));
  EXPECT_THAT(w.errors[4], HasSubstr("line 5, field 5 (limit value): limit mode P needs a value"));
  EXPECT_THAT(w.errors[5], HasSubstr("line 6, field 6 (duration): a duration of 0 s is not positive"));
  EXPECT_THAT(w.errors[6], HasSubstr("line 7, field 3 (value): -1 is negative"));
  EXPECT_THAT(w.errors[7], HasSubstr("line 7, field 8 (end operation): \"=\" is not <= or >="));
  EXPECT_THAT(w.errors[8], HasSubstr("line 9: 13 tab-separated fields, 12 expected"));
}

// Random valid rows, written and read: the same rows, whatever the digits.
TEST(MwfRoundTrip, AnyRowsWrittenReadBackEqualAndTheTextIsAFixedPoint) {
  std::mt19937_64 rng(27);
  std::uniform_real_distribution<double> mag(0.0, 1.0);
  std::uniform_int_distribution<int> pick(0, 1 << 20);
  auto number = [&] {
    const double scales[] = {1e-7, 1e-3, 1, 37, 1e4, 1e9};
    return mag(rng) * scales[pick(rng) % 6];
  };
  for (int trial = 0; trial < 300; ++trial) {
    std::vector<WaveformRow> rows(1 + pick(rng) % 20);
    for (WaveformRow& r : rows) {
      r.state = "CDR"[pick(rng) % 3];
      r.control = "IP"[pick(rng) % 2];
      r.value = r.state == 'R' ? 0.0 : number();
      r.duration_s = number() + 1e-9;
      const int end = pick(rng) % 2;
      r.end_mode = end ? 'V' : kEmpty;
      r.end_operation = end ? (r.state == 'C' ? ">=" : "<=") : "";
      r.end_value = end ? number() : 0.0;
      r.limit_mode = "_IPR"[pick(rng) % 4];
      if (r.limit_mode == '_') r.limit_mode = kEmpty;
      r.limit_value = r.limit_mode == kEmpty ? 0.0 : number() + 1e-9;
      r.report_mode = pick(rng) % 2 ? 'T' : kEmpty;
      r.report_value = r.report_mode == kEmpty ? 0.0 : number() + 1e-9;
      r.range = "A1234"[pick(rng) % 5];
    }
    const std::string text = format_waveform(rows);
    const ParsedWaveform back = parse_waveform(text);
    ASSERT_TRUE(back.ok()) << back.errors.front() << "\n" << text;
    ASSERT_EQ(back.rows, rows) << text;
    ASSERT_EQ(format_waveform(back.rows), text);
  }
}

TEST(MwfRows, AProfileOfCurrentsBecomesRunLengthRowsOnTheTickGrid) {
  WaveformEnds ends;
  ends.discharge_end_v = 34;
  ends.discharge_limit_v = 33;
  ends.charge_end_v = 42.5;
  ends.charge_limit_v = 42.5;
  const auto rows = waveform_rows({0, 0.1 + 0.2, 0.30000000000000004, 0.3, -1}, 0.1, ends);
  ASSERT_EQ(rows.size(), 3u);
  EXPECT_EQ(rows[1].duration_s, 0.3);  // three ticks of 0.1 s, rounded to the file's digits
  const std::string text = format_waveform(rows);
  EXPECT_EQ(text.substr(0, text.find('\n') + 1), "R\tI\t0\tV\t33\t0.1\tV\t<=\t34\tT\t0.1\tA\r\n");
  EXPECT_TRUE(is_waveform_path("drive.MWF"));
  EXPECT_TRUE(is_waveform_path("a/b/drive.mwf"));
  EXPECT_FALSE(is_waveform_path("drive.csv"));
}

}  // namespace
}  // namespace hilstand::mwf
