#include "demand/flight_plan.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "common/error.h"
#include "support/input_error.h"

namespace hilstand {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

const char* kInlinePlan = R"([plan]
name = "test"

[aircraft]
mass = { value = 21.5, unit = "kg" }
eta_p = 0.7652
eta_e = 0.85
lambda = 1.37
[aircraft.drag]
c1 = 53.9
c2 = -2.4
c3 = 0.07
c4 = 0.56

[[segment]]
duration = { value = 60, unit = "s" }
climb_angle = { value = 2.8, unit = "deg" }
airspeed = { value = 0, unit = "m/s" }
acceleration = { value = 0.4, unit = "m/s2" }

[[segment]]
duration = { value = 1, unit = "min" }
climb_angle = { value = 0, unit = "rad" }
)";

std::string error_of(const std::string& text) {
  return testing::input_error_of([&] { parse_flight_plan("bad.toml", text); });
}

using testing::replace_first;

TEST(FlightPlan, ReadsAnInlineAircraftAndContinuesAirspeed) {
  const FlightPlan p = parse_flight_plan("ok.toml", kInlinePlan);
  EXPECT_DOUBLE_EQ(p.aircraft.mass_kg, 21.5);
  EXPECT_DOUBLE_EQ(p.aircraft.low_speed_limit_m_s, 15.0);  // the paper's default
  EXPECT_DOUBLE_EQ(p.aircraft.low_speed_slope_n_s_per_m, 3.0);
  ASSERT_EQ(p.segments.size(), 2u);
  EXPECT_DOUBLE_EQ(p.segments[1].duration_s, 60.0);
  EXPECT_TRUE(p.segments[1].airspeed_continued);
  EXPECT_DOUBLE_EQ(p.segments[1].initial_airspeed_m_s, 24.0);
  EXPECT_DOUBLE_EQ(p.lower_fraction, 0.30);
  EXPECT_DOUBLE_EQ(p.upper_fraction, 0.30);
}

TEST(FlightPlan, ReadsUncertaintyFractions) {
  const FlightPlan p = parse_flight_plan("ok.toml", std::string(kInlinePlan) + "[uncertainty]\nlower = 0.2\nupper = 0.4\n");
  EXPECT_DOUBLE_EQ(p.lower_fraction, 0.2);
  EXPECT_DOUBLE_EQ(p.upper_fraction, 0.4);
}

TEST(FlightPlan, UnknownKeysAreRejectedWithLineAndColumn) {
  const std::string e = error_of(replace_first(kInlinePlan, "c4 = 0.56", "c4 = 0.56\nc5 = 1.0"));
  EXPECT_THAT(e, HasSubstr("bad.toml:14:1: unknown key 'c5' in [aircraft.drag]"));
  EXPECT_THAT(error_of(replace_first(kInlinePlan, "[[segment]]\nduration", "[[segment]]\nspeed = 3\nduration")),
              HasSubstr("bad.toml:16:1: unknown key 'speed' in [[segment]] #1"));
}

TEST(FlightPlan, WrongUnitsNameTheKeyAndTheUnitsAllowed) {
  const std::string e = error_of(replace_first(kInlinePlan, R"(value = 60, unit = "s")", R"(value = 60, unit = "m")"));
  EXPECT_THAT(e, HasSubstr("bad.toml:16:33:"));
  EXPECT_THAT(e, HasSubstr("'duration': unit \"m\" is not one of"));
}

TEST(FlightPlan, EveryProblemIsReportedAtOnce) {
  std::string text = replace_first(kInlinePlan, "eta_e = 0.85", "eta_e = 85");
  text = replace_first(text, "lambda = 1.37\n", "");
  text = replace_first(text, R"(value = 60, unit = "s")", R"(value = -60, unit = "s")");
  const std::string e = error_of(text);
  EXPECT_THAT(e, HasSubstr("bad.toml:7:9: 'eta_e' is an efficiency: it must be in (0, 1], is 85"));
  EXPECT_THAT(e, HasSubstr("missing key 'lambda'"));
  EXPECT_THAT(e, HasSubstr("'duration' must be positive, is -60"));
}

TEST(FlightPlan, FirstSegmentNeedsAnAirspeed) {
  EXPECT_THAT(error_of(replace_first(kInlinePlan, "airspeed = { value = 0, unit = \"m/s\" }\n", "")),
              HasSubstr("the first segment needs 'airspeed'"));
}

TEST(FlightPlan, RejectsADecelerationBelowZeroAirspeed) {
  const std::string e = error_of(replace_first(kInlinePlan, "climb_angle = { value = 0, unit = \"rad\" }",
                                         "climb_angle = { value = 0, unit = \"rad\" }\n"
                                         "acceleration = { value = -1, unit = \"m/s2\" }"));
  EXPECT_THAT(e, HasSubstr("airspeed would fall below zero in [[segment]] #2"));
}

TEST(FlightPlan, NeedsAnAircraftAndNotTwo) {
  const std::string no_aircraft = kInlinePlan;
  const auto start = no_aircraft.find("[aircraft]");
  const auto end = no_aircraft.find("[[segment]]");
  EXPECT_THAT(error_of(no_aircraft.substr(0, start) + no_aircraft.substr(end)), HasSubstr("no aircraft"));
  EXPECT_THAT(error_of(replace_first(kInlinePlan, "name = \"test\"", "name = \"test\"\naircraft = \"x.toml\"")),
              HasSubstr("not both"));
}

TEST(FlightPlan, SyntaxErrorsHaveAPosition) {
  EXPECT_THAT(error_of("[plan\nname = 1\n"), HasSubstr("bad.toml:1:"));
}

TEST(FlightPlan, ProblemsInTheAircraftFileNameBothFiles) {
  const auto dir = std::filesystem::path(HILSTAND_BINARY_DIR) / "flight_plan_test";
  std::filesystem::create_directories(dir / "aircraft");
  std::ofstream(dir / "aircraft" / "bad.toml") << "[aircraft]\nmass = { value = 21.5, unit = \"kg\" }\n"
                                                  "eta_p = 0.7\neta_e = 0.8\nlambda = 1.0\nwings = 2\n"
                                                  "[aircraft.drag]\nc1 = 1\nc2 = 0\nc3 = 0\nc4 = 0\n";
  std::string text = kInlinePlan;
  text = text.substr(0, text.find("[aircraft]")) + text.substr(text.find("[[segment]]"));
  text = replace_first(text, "name = \"test\"", "name = \"test\"\naircraft = \"aircraft/bad.toml\"");
  try {
    parse_flight_plan((dir / "plan.toml").string(), text);
    FAIL() << "no error";
  } catch (const InputError& e) {
    EXPECT_THAT(e.what(), HasSubstr("plan.toml:3:12: aircraft file"));
    EXPECT_THAT(e.what(), HasSubstr("bad.toml:6:1: unknown key 'wings' in [aircraft]"));
  }
  EXPECT_THAT(error_of(replace_first(kInlinePlan, "[aircraft]", "[aircraft_]")), HasSubstr("unknown key 'aircraft_'"));
}

TEST(FlightPlan, MissingFileIsAnInputError) {
  EXPECT_THROW(load_flight_plan("/nonexistent/plan.toml"), InputError);
}

TEST(FlightPlan, ShippedAircraftFileLoads) {
  const AircraftParams a = load_aircraft_file(std::string(HILSTAND_SOURCE_DIR) + "/profiles/aircraft/edge540t.toml");
  EXPECT_NEAR(a.mass_kg, 21.50, 0.005);
  EXPECT_DOUBLE_EQ(a.lambda, 1.37);
  EXPECT_DOUBLE_EQ(a.c3_n_s2_per_m2, 0.07);
  EXPECT_THAT(a.name, Not(HasSubstr("default")));
}

}  // namespace
}  // namespace hilstand
