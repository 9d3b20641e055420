#include "model/load_profile.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/error.h"
#include "common/table.h"
#include "support/input_error.h"

namespace hilstand {
namespace {

using ::testing::HasSubstr;

std::string error_of(const std::string& text) {
  return testing::input_error_of([&] { profile_from_table(parse_numeric_table(text, "p.csv")); });
}

TEST(LoadProfile, ReadsCurrentAndHoldsBetweenSamples) {
  const auto p = profile_from_table(parse_numeric_table("time_s,current_a\n0,1\n0.1,2\n0.2,3\n", "p.csv"));
  EXPECT_EQ(p.kind, LoadProfile::Kind::kCurrent);
  EXPECT_DOUBLE_EQ(p.value_at(0.15), 2.0);
  EXPECT_DOUBLE_EQ(p.value_at(5.0), 3.0);
  EXPECT_NEAR(p.nominal_step_s(), 0.1, 1e-12);
}

TEST(LoadProfile, ReadsPower) {
  const auto p = profile_from_table(parse_numeric_table("time_s,power_w\n0,8\n1,8\n", "p.csv"));
  EXPECT_EQ(p.kind, LoadProfile::Kind::kPower);
}

TEST(LoadProfile, RejectsTimeGoingBack) {
  EXPECT_THAT(error_of("time_s,current_a\n0,1\n0.1,2\n0.05,3\n"), HasSubstr("p.csv:4: time_s 0.05 goes back"));
  EXPECT_THAT(error_of("time_s,current_a\n1,1\n1,2\n"), HasSubstr("a profile needs a duration"));
}

TEST(LoadProfile, KeepsARepeatedTimeAsAnInstantaneousChange) {
  // A cycler logs the step change at the same time: 2 A until 0.1 s, then 3 A (the later row) from 0.1 s on.
  const auto p = profile_from_table(parse_numeric_table("time_s,current_a\n0,1\n0.1,2\n0.1,3\n0.2,4\n", "p.csv"));
  ASSERT_EQ(p.time_s.size(), 4u);
  EXPECT_DOUBLE_EQ(p.value_at(0.05), 1.0);
  EXPECT_DOUBLE_EQ(p.value_at(0.1), 3.0);
  EXPECT_DOUBLE_EQ(p.value_at(0.15), 3.0);
  EXPECT_NEAR(p.nominal_step_s(), 0.1, 1e-12);  // the zero step is no step
}

TEST(LoadProfile, RejectsGaps) {
  EXPECT_THAT(error_of("time_s,current_a\n0,1\n0.1,2\n0.2,2\n0.5,3\n0.6,1\n"), HasSubstr("p.csv:5: gap of 0.300 s"));
}

TEST(LoadProfile, RejectsNonFiniteValues) {
  EXPECT_THAT(error_of("time_s,current_a\n0,1\n0.1,nan\n0.2,1\n"), HasSubstr("p.csv:3: non-finite"));
  EXPECT_THAT(error_of("time_s,current_a\n0,1\n0.1,inf\n0.2,1\n"), HasSubstr("p.csv:3: non-finite"));
}

TEST(LoadProfile, RejectsMissingColumns) {
  EXPECT_THAT(error_of("time_s,voltage_v\n0,1\n1,2\n"), HasSubstr("needs a 'current_a' or a 'power_w' column"));
}

TEST(NumericTable, ReportsBadRowsWithLineNumbers) {
  try {
    parse_numeric_table("time_s,current_a\n0,1\n# comment\n0.1,abc\n0.2\n", "t.csv");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("t.csv:4: column 'current_a': 'abc' is not a number"));
    EXPECT_THAT(e.what(), HasSubstr("t.csv:5: expected 2 fields"));
  }
}

TEST(NumericTable, ReadsTabAndSpaceSeparated) {
  const auto t = parse_numeric_table("Timestamp\tpower\tvoltage\n0.00\t0.00\t4.10\n1.00\t8.00\t4.05\n", "n.txt");
  EXPECT_EQ(t.columns.size(), 3u);
  EXPECT_DOUBLE_EQ(t.rows[1][2], 4.05);
  const auto s = parse_numeric_table("a b\n1   2\n", "s.txt");
  EXPECT_DOUBLE_EQ(s.rows[0][1], 2.0);
}

}  // namespace
}  // namespace hilstand
