// The runner's cross-checks of a reading (runner/reading_check.h) on
// hand-made readings: each fires on the reading it exists for, and stays
// quiet on a reading just inside its threshold.
#include "runner/reading_check.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <deque>
#include <limits>

namespace hilstand {
namespace {

using ::testing::HasSubstr;
using Kind = ReadingVerdict::Kind;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// The default plan: two packs, cut-off 17 V, pack maximum 21.25 V, 100 A of
// discharge, no charge; the thresholds of PlausibilitySettings.
RunPlan two_packs() { return RunPlan{}; }

// A healthy reading: 20 A from the cycler, all of it through the string, 40 V.
StandReading healthy(double current_a = 20.0) {
  StandReading r;
  r.cycler_current_a = current_a;
  r.battery_current_a = current_a;
  r.string_voltage_v = 40.0;
  r.pack_voltage_v = {20.0, 20.0};
  return r;
}

// Nothing connected, the cycler took `setpoint_a`.
Commanded open_at(double setpoint_a) { return {kOpenCircuitOhm, setpoint_a}; }

// Feeds `reading` n times a tick apart from *t_s; returns the verdict of the last.
ReadingVerdict feed(ReadingCheck& check, const StandReading& reading, const Commanded& commanded, int n, double& t_s) {
  ReadingVerdict v;
  for (int i = 0; i < n; ++i) {
    t_s += 0.1;
    v = check.against_plan(reading, t_s, commanded);
    if (!v.ok()) return v;
  }
  return v;
}

TEST(ReadingCheckPlausible, AHealthyReadingIsBelieved) {
  const RunPlan plan = two_packs();
  const ReadingCheck check(plan);
  const ReadingVerdict v = check.plausible(healthy(), 1.0);
  EXPECT_TRUE(v.ok());
  EXPECT_TRUE(v.reason.empty());
}

TEST(ReadingCheckPlausible, AnyValueNotANumberIsNotBelievedAndNamed) {
  const RunPlan plan = two_packs();
  const ReadingCheck check(plan);
  StandReading r = healthy();
  r.cycler_current_a = kNaN;
  EXPECT_EQ(check.plausible(r, 1.0).kind, Kind::kNotANumber);
  EXPECT_THAT(check.plausible(r, 1.0).reason, HasSubstr("the cycler current (4,7)"));
  r = healthy();
  r.string_voltage_v = std::numeric_limits<double>::infinity();
  EXPECT_EQ(check.plausible(r, 1.0).kind, Kind::kNotANumber);
  r = healthy();
  r.battery_current_a = kNaN;
  EXPECT_EQ(check.plausible(r, 1.0).kind, Kind::kNotANumber);
  r = healthy();
  r.pack_voltage_v[1] = kNaN;
  const ReadingVerdict v = check.plausible(r, 1.0);
  EXPECT_EQ(v.kind, Kind::kNotANumber);
  EXPECT_THAT(v.reason, HasSubstr("pack 2 voltage (aux input 2)"));
}

TEST(ReadingCheckPlausible, APackVoltageOutsideZeroToTheMaximumIsNotBelievedAndNeverACutoff) {
  const RunPlan plan = two_packs();
  const ReadingCheck check(plan);
  StandReading r = healthy();
  r.pack_voltage_v[0] = -0.01;  // below the cut-off too: a wiring fault, not an empty pack
  EXPECT_EQ(check.plausible(r, 1.0).kind, Kind::kPackVoltageOutOfRange);
  r.pack_voltage_v[0] = 21.26;
  EXPECT_EQ(check.plausible(r, 1.0).kind, Kind::kPackVoltageOutOfRange);
  r.pack_voltage_v[0] = 21.25;  // the limit itself is believed
  EXPECT_TRUE(check.plausible(r, 1.0).ok());
  r.pack_voltage_v[0] = 0.0;
  EXPECT_TRUE(check.plausible(r, 1.0).ok());
}

TEST(ReadingCheckPlausible, AStringVoltageOutsideZeroToPacksTimesTheMaximumIsNotBelieved) {
  const RunPlan plan = two_packs();
  const ReadingCheck check(plan);
  StandReading r = healthy();
  r.string_voltage_v = 2 * 21.25 + 0.01;
  EXPECT_EQ(check.plausible(r, 1.0).kind, Kind::kStringVoltageOutOfRange);
  r.string_voltage_v = -0.01;
  EXPECT_EQ(check.plausible(r, 1.0).kind, Kind::kStringVoltageOutOfRange);
  r.string_voltage_v = 2 * 21.25;
  EXPECT_TRUE(check.plausible(r, 1.0).ok());
}

TEST(ReadingCheckPlausible, AChargeCurrentBeyondTheExperimentsLimitAndItsToleranceIsNotBelieved) {
  RunPlan plan = two_packs();  // no charging allowed; 0.5 A of tolerance
  const ReadingCheck check(plan);
  EXPECT_TRUE(check.plausible(healthy(-0.49), 1.0).ok());
  ReadingVerdict v = check.plausible(healthy(-0.51), 1.0);
  EXPECT_EQ(v.kind, Kind::kChargeCurrent);
  EXPECT_THAT(v.reason, HasSubstr("battery current"));
  StandReading cycler_only = healthy(0.0);
  cycler_only.cycler_current_a = -0.6;  // the cycler charges, the string sensor sees nothing
  v = check.plausible(cycler_only, 1.0);
  EXPECT_EQ(v.kind, Kind::kChargeCurrent);
  EXPECT_THAT(v.reason, HasSubstr("cycler current"));

  plan.limits.max_charge_current_a = 2.0;  // an experiment that charges
  const ReadingCheck charging(plan);
  EXPECT_TRUE(charging.plausible(healthy(-2.4), 1.0).ok());
  EXPECT_EQ(charging.plausible(healthy(-2.6), 1.0).kind, Kind::kChargeCurrent);
}

TEST(ReadingCheckAgainstPlan, APackAtTheCutoffEndsTheRunAsPlanned) {
  const RunPlan plan = two_packs();
  ReadingCheck check(plan);
  StandReading r = healthy();
  r.pack_voltage_v[1] = 17.001;
  EXPECT_TRUE(check.against_plan(r, 1.0, open_at(20)).ok());
  r.pack_voltage_v[1] = 17.0;  // at the cut-off counts
  const ReadingVerdict v = check.against_plan(r, 1.1, open_at(20));
  EXPECT_EQ(v.kind, Kind::kCutoff);
  EXPECT_THAT(v.reason, HasSubstr("pack 2 reached 17.000 V"));
}

TEST(ReadingCheckAgainstPlan, ABatteryCurrentAboveTheDischargeLimitEndsTheRun) {
  const RunPlan plan = two_packs();
  ReadingCheck check(plan);
  EXPECT_TRUE(check.against_plan(healthy(100.0), 1.0, open_at(100)).ok());
  EXPECT_EQ(check.against_plan(healthy(100.01), 1.1, open_at(100)).kind, Kind::kDischargeCurrent);
}

TEST(ReadingCheckAgainstPlan, CurrentThroughTheStringWithAllRelaysOpenFiresOnTheEighthReadingInARow) {
  const RunPlan plan = two_packs();
  ReadingCheck check(plan);
  StandReading stuck = healthy();
  stuck.battery_current_a = 20.0 + 4.0;  // 10 ohm across 40 V that we did not connect
  double t_s = 0;
  EXPECT_TRUE(feed(check, stuck, open_at(20), 7, t_s).ok());
  const ReadingVerdict v = feed(check, stuck, open_at(20), 1, t_s);
  EXPECT_EQ(v.kind, Kind::kCurrentBalance);
  EXPECT_THAT(v.reason, HasSubstr("stuck closed"));
}

TEST(ReadingCheckAgainstPlan, ABalanceWithinItsToleranceOrInterruptedStaysQuiet) {
  const RunPlan plan = two_packs();
  ReadingCheck check(plan);
  StandReading noisy = healthy();
  noisy.battery_current_a = 20.0 + 1.69;  // within 1.7 A
  double t_s = 0;
  EXPECT_TRUE(feed(check, noisy, open_at(20), 100, t_s).ok());
  StandReading off = healthy();
  off.battery_current_a = 20.0 + 1.8;
  for (int round = 0; round < 5; ++round) {  // 7 off, 1 good: the count starts again each time
    EXPECT_TRUE(feed(check, off, open_at(20), 7, t_s).ok());
    EXPECT_TRUE(feed(check, healthy(), open_at(20), 1, t_s).ok());
  }
}

TEST(ReadingCheckAgainstPlan, AResistorWeConnectedThatDrawsNothingFiresAndOneThatDrawsVOverRDoesNot) {
  const RunPlan plan = two_packs();
  ReadingCheck check(plan);
  const Commanded ten_ohm{10.0, 20.0};
  StandReading drawing = healthy();
  drawing.battery_current_a = 20.0 + 40.0 / 10.0 + 1.85;  // tolerance 1.7 A + 5 % of 4 A
  double t_s = 0;
  EXPECT_TRUE(feed(check, drawing, ten_ohm, 50, t_s).ok());
  const ReadingVerdict v = feed(check, healthy(), ten_ohm, 8, t_s);  // no current through the resistor
  EXPECT_EQ(v.kind, Kind::kCurrentBalance);
  EXPECT_THAT(v.reason, HasSubstr("stuck open"));
}

TEST(ReadingCheckAgainstPlan, SwitchingTheRelaysOrRestoringTheLinkStartsTheBalanceCountAgain) {
  const RunPlan plan = two_packs();
  ReadingCheck check(plan);
  StandReading off = healthy();
  off.battery_current_a = 24.0;
  double t_s = 0;
  EXPECT_TRUE(feed(check, off, open_at(20), 7, t_s).ok());
  check.relays_switched();
  EXPECT_TRUE(feed(check, off, open_at(20), 7, t_s).ok());
  check.link_restored();
  EXPECT_TRUE(feed(check, off, open_at(20), 7, t_s).ok());
  EXPECT_EQ(feed(check, off, open_at(20), 1, t_s).kind, Kind::kCurrentBalance);
}

TEST(ReadingCheckAgainstPlan, ACyclerOffItsSetPointForTenReadingsInARowFires) {
  const RunPlan plan = two_packs();
  ReadingCheck check(plan);
  const StandReading off = healthy(22.2);  // 2.2 A off 20 A: over 1.7 A + 2 % of 20 A, under 3 x that
  double t_s = 0;
  EXPECT_TRUE(feed(check, off, open_at(20), 9, t_s).ok());
  EXPECT_EQ(feed(check, off, open_at(20), 1, t_s).kind, Kind::kSetPointNotFollowed);
}

TEST(ReadingCheckAgainstPlan, ACyclerWithinToleranceOfItsSetPointOrBackOnItStaysQuiet) {
  const RunPlan plan = two_packs();
  ReadingCheck check(plan);
  double t_s = 0;
  EXPECT_TRUE(feed(check, healthy(22.05), open_at(20), 100, t_s).ok());  // within 2.1 A
  for (int round = 0; round < 5; ++round) {
    EXPECT_TRUE(feed(check, healthy(22.2), open_at(20), 9, t_s).ok());
    EXPECT_TRUE(feed(check, healthy(20.0), open_at(20), 1, t_s).ok());
  }
  // A restored link starts the count again too.
  EXPECT_TRUE(feed(check, healthy(22.2), open_at(20), 9, t_s).ok());
  check.link_restored();
  EXPECT_TRUE(feed(check, healthy(22.2), open_at(20), 9, t_s).ok());
}

TEST(ReadingCheckAgainstPlan, MoreThanFiveReadingsFarOffTheSetPointWithinTenSecondsFire) {
  const RunPlan plan = two_packs();
  ReadingCheck check(plan);
  const StandReading foreign = healthy(27.0);  // 7 A off: over 3 x 2.1 A, another client's set point
  double t_s = 0;
  for (int i = 0; i < 5; ++i) {
    EXPECT_TRUE(feed(check, foreign, open_at(20), 1, t_s).ok()) << i;
    EXPECT_TRUE(feed(check, healthy(), open_at(20), 9, t_s).ok()) << i;  // one a second, never 10 in a row
  }
  const ReadingVerdict v = feed(check, foreign, open_at(20), 1, t_s);  // the sixth within 10 s
  EXPECT_EQ(v.kind, Kind::kSetPointOutliers);
  EXPECT_THAT(v.reason, HasSubstr("another client"));
}

TEST(ReadingCheckAgainstPlan, ReadingsFarOffTheSetPointButSpreadOverMoreThanTheWindowStayQuiet) {
  const RunPlan plan = two_packs();
  ReadingCheck check(plan);
  double t_s = 0;
  for (int i = 0; i < 20; ++i) {  // one every 2.5 s: at most 4 within any 10 s
    EXPECT_TRUE(feed(check, healthy(27.0), open_at(20), 1, t_s).ok()) << i;
    EXPECT_TRUE(feed(check, healthy(), open_at(20), 24, t_s).ok()) << i;
  }
}

TEST(OverInWindow, CountsOnlyTheEventsWithinTheWindowAndHoldsNoMore) {
  std::deque<double> times_s;
  for (int i = 0; i < 10; ++i) EXPECT_FALSE(over_in_window(times_s, i * 1.0, 10.0, 10)) << i;
  EXPECT_FALSE(over_in_window(times_s, 10.0, 10.0, 10));  // the one at 0 s has left the window
  EXPECT_EQ(times_s.size(), 10u);
  EXPECT_TRUE(over_in_window(times_s, 10.5, 10.0, 10));  // 11 within (0.5, 10.5]
  for (int i = 0; i < 100; ++i) over_in_window(times_s, 100.0 + i * 5.0, 10.0, 10);
  EXPECT_LE(times_s.size(), 3u);  // bounded by what the window holds
}

}  // namespace
}  // namespace hilstand
