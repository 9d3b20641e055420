// Experiment and campaign files: a valid file becomes plain structs in SI
// units; each kind of mistake is reported with file, line and column, and all
// of them at once.

#include "experiments/experiment.h"

#include <unistd.h>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "common/error.h"

#include "support/temp_dir.h"

namespace hilstand::experiments {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

// The experiment the tests start from; each test breaks one thing.
constexpr const char* kExperiment = R"(# test experiment
[experiment]
name = "t-nominal"
seed = 5

[stand]
rig = "../rigs/stand.toml"
channel = 1

[battery]
initial_soc = 0.95

[[battery.pack]]
file = "../batteries/pack.toml"
q_max = { value = 23650, unit = "C" }

[[battery.pack]]
file = "../batteries/pack.toml"
R_s = { value = 25, unit = "mohm" }

[profile]
current = "../currents/flight.csv"

[flight_plan]
file = "../plans/plan.toml"

[[parasitic]]
at = { value = 8, unit = "s" }
resistance = { value = 5, unit = "ohm" }

[[parasitic]]
at = { value = 2, unit = "s" }
resistance = { value = 10, unit = "ohm" }
until = { value = 4, unit = "s" }

[safety]
pack_min_voltage = { value = 17, unit = "V" }
pack_max_voltage = { value = 21.25, unit = "V" }
max_discharge_current = { value = 50, unit = "A" }
max_charge_current = { value = 0, unit = "A" }
watchdog = { value = 2, unit = "s" }

[prognoser]
prediction_interval = { value = 10, unit = "s" }
load_bound_fraction = 0.3
detection_threshold = { value = 500, unit = "mA" }

[metadata]
operator = "A. Tester"
pack_serials = ["S1", "S2"]
notes = "bench 3"
humidity = "40 %"
)";

class ExperimentTest : public ::testing::Test {
 protected:
  ExperimentTest() {
    for (const char* sub : {"experiments", "rigs", "batteries", "currents", "plans"}) fs::create_directory(dir_ / sub);
    std::ifstream pack(std::string(HILSTAND_SOURCE_DIR) + "/profiles/batteries/edge540-pack.toml");
    std::ostringstream text;
    text << pack.rdbuf();
    write("batteries/pack.toml", text.str());
    // 10 s at 10 Hz, 20 A, with a 30 A step at 5 s.
    std::string csv = "time_s,current_a\n";
    for (int i = 0; i <= 100; ++i) csv += fmt::format("{:.1f},{}\n", i * 0.1, i >= 50 ? 30 : 20);
    write("currents/flight.csv", csv);
    // The shipped plan, its aircraft named by absolute path: a plan is loaded as the run loads it.
    std::ifstream plan(std::string(HILSTAND_SOURCE_DIR) + "/profiles/flightplans/edge540-sample.toml");
    std::ostringstream plan_text;
    plan_text << plan.rdbuf();
    std::string plan_toml = plan_text.str();
    const std::string aircraft = "\"../aircraft/edge540t.toml\"";
    plan_toml.replace(plan_toml.find(aircraft), aircraft.size(),
                      "\"" + std::string(HILSTAND_SOURCE_DIR) + "/profiles/aircraft/edge540t.toml\"");
    write("plans/plan.toml", plan_toml);
    write("rigs/stand.toml",
          "[rig]\nname = \"test rig\"\n[[channel]]\n[[channel.pack]]\n[[channel.pack]]\n"
          "[[channel.relay]]\nrelay = 1\nresistance = { value = 10, unit = \"ohm\" }\n"
          "[[channel.relay]]\nrelay = 2\nresistance = { value = 5000, unit = \"mohm\" }\n");
  }

  std::string write(const std::string& rel, const std::string& text) {
    const fs::path p = dir_ / rel;
    std::ofstream(p) << text;
    return p.string();
  }
  // The experiment with `from` replaced by `to` (which must be there), written to a file.
  std::string variant(const std::string& from, const std::string& to, const std::string& name = "e.toml") {
    std::string text = kExperiment;
    const auto at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    if (at != std::string::npos) text.replace(at, from.size(), to);
    return write("experiments/" + name, text);
  }
  static std::int64_t line_of(const std::string& text, const std::string& needle) {
    const auto at = text.find(needle);
    return at == std::string::npos ? -1 : 1 + std::count(text.begin(), text.begin() + static_cast<long>(at), '\n');
  }
  std::vector<Diagnostic> problems(const std::string& path) { return read_experiment(path).diagnostics; }

  hilstand::testing::TempDir tmp_{"hilstand-experiments"};
  fs::path dir_ = tmp_.path();
};

std::string all(const std::vector<Diagnostic>& ds) {
  std::string s;
  for (const auto& d : ds) s += d.format() + "\n";
  return s;
}

TEST_F(ExperimentTest, ValidFileBecomesPlainStructsInSiUnits) {
  const std::string path = write("experiments/e.toml", kExperiment);
  const auto loaded = read_experiment(path);
  ASSERT_TRUE(loaded.ok()) << all(loaded.diagnostics);
  const Experiment& e = *loaded.value;
  EXPECT_EQ(e.name, "t-nominal");
  EXPECT_EQ(e.seed, 5u);
  EXPECT_EQ(e.text, kExperiment);
  EXPECT_EQ(e.stand.kind, StandSpec::Kind::kSimulatedRig);
  EXPECT_EQ(e.stand.rig_path, (dir_ / "rigs/stand.toml").string());  // relative to the experiment's directory
  ASSERT_EQ(e.battery.packs.size(), 2u);
  EXPECT_DOUBLE_EQ(e.battery.initial_soc, 0.95);
  EXPECT_DOUBLE_EQ(e.battery.packs[0].params.q_max_c, 23650);
  EXPECT_DOUBLE_EQ(e.battery.packs[1].params.R_s_ohm, 0.025);
  EXPECT_DOUBLE_EQ(e.battery.packs[1].params.q_max_c, 23638.68);  // the file's, not overridden
  EXPECT_DOUBLE_EQ(e.profile.end_s(), 10.0);
  ASSERT_EQ(e.parasitic.size(), 2u);  // sorted by time
  EXPECT_DOUBLE_EQ(e.parasitic[0].at_s, 2);
  EXPECT_DOUBLE_EQ(*e.parasitic[0].until_s, 4);
  EXPECT_DOUBLE_EQ(e.parasitic[1].resistance_ohm, 5);
  EXPECT_FALSE(e.parasitic[1].until_s.has_value());
  EXPECT_EQ(e.safety.watchdog, std::chrono::milliseconds(2000));
  EXPECT_DOUBLE_EQ(e.safety.pack_min_voltage_v, 17);
  EXPECT_EQ(e.prognoser.prediction_interval_s, 10.0);
  EXPECT_DOUBLE_EQ(e.prognoser.detection_threshold_a, 0.5);
  EXPECT_EQ(e.metadata.operator_name, "A. Tester");
  EXPECT_THAT(e.metadata.pack_serials, ::testing::ElementsAre("S1", "S2"));
  EXPECT_EQ(e.metadata.extra.at("humidity"), "40 %");
}

// A string of up to eight packs in series is accepted; a ninth is refused at
// the packs' first table, naming the file and the limit.
TEST_F(ExperimentTest, UpToEightPacksAreAcceptedAndANinthIsRefusedAtItsFileAndLine) {
  const std::string pack = "[[battery.pack]]\nfile = \"../batteries/pack.toml\"\n\n";
  std::string six;
  for (int k = 0; k < 6; ++k) six += pack;
  // (The test rig's channel has two packs, which is reported too: only the count is checked here.)
  const auto eight = problems(variant("[profile]", six + "[profile]", "eight.toml"));
  EXPECT_THAT(all(eight), ::testing::Not(HasSubstr("packs given"))) << all(eight);

  const std::string path = variant("[profile]", six + pack + "[profile]", "nine.toml");
  const auto ds = problems(path);
  const auto count = std::find_if(ds.begin(), ds.end(), [](const Diagnostic& d) {
    return d.message.find("packs given") != std::string::npos;
  });
  ASSERT_NE(count, ds.end()) << all(ds);
  EXPECT_EQ(count->file, path);
  EXPECT_EQ(count->line, line_of(kExperiment, "[[battery.pack]]"));
  EXPECT_THAT(count->message, HasSubstr("9 packs given: expected 1 to 8 [[battery.pack]]"));
}

TEST_F(ExperimentTest, UnknownKeyIsReportedAtItsPosition) {
  const std::string path = variant("seed = 5", "seed = 5\nsed = 6");
  const auto ds = problems(path);
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_EQ(ds[0].file, path);
  EXPECT_EQ(ds[0].line, 5);
  EXPECT_EQ(ds[0].column, 1);
  EXPECT_THAT(ds[0].message, HasSubstr("unknown key 'sed' in [experiment]"));
  EXPECT_THAT(ds[0].message, HasSubstr("name, description, seed"));
}

TEST_F(ExperimentTest, MissingKeyNamesWhatIsExpected) {
  const std::string path = variant("watchdog = { value = 2, unit = \"s\" }\n", "");
  const auto ds = problems(path);
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_THAT(ds[0].message, HasSubstr("missing key 'watchdog'"));
  EXPECT_THAT(ds[0].message, HasSubstr("unit"));
  EXPECT_GT(ds[0].line, 0);
}

TEST_F(ExperimentTest, WrongTypeIsReported) {
  const std::string path = variant("seed = 5", "seed = \"five\"");
  const auto ds = problems(path);
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_EQ(ds[0].line, 4);
  EXPECT_THAT(ds[0].message, HasSubstr("'seed' must be an integer, found a string"));
}

TEST_F(ExperimentTest, WrongUnitIsReported) {
  const std::string path = variant("pack_min_voltage = { value = 17, unit = \"V\" }",
                                   "pack_min_voltage = { value = 17, unit = \"A\" }");
  const auto ds = problems(path);
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_THAT(ds[0].message, HasSubstr("unit \"A\" is not one of \"V\" or \"mV\""));
}

TEST_F(ExperimentTest, ValuesOutOfRangeAreReported) {
  std::string text = kExperiment;
  text.replace(text.find("initial_soc = 0.95"), 18, "initial_soc = 1.5");
  text.replace(text.find("watchdog = { value = 2,"), 23, "watchdog = { value = 90,");
  text.replace(text.find("pack_max_voltage = { value = 21.25"), 34, "pack_max_voltage = { value = 16");
  const std::string path = write("experiments/e.toml", text);
  const auto ds = problems(path);
  ASSERT_EQ(ds.size(), 3u) << all(ds);
  EXPECT_EQ(ds[0].line, line_of(text, "initial_soc"));
  EXPECT_THAT(ds[0].message, HasSubstr("0 < initial_soc <= 1"));
  EXPECT_THAT(ds[1].message, HasSubstr("must be below 'pack_max_voltage'"));
  EXPECT_THAT(ds[2].message, HasSubstr("'watchdog' = 90 s is out of range: expected 0.2 s to 60 s"));
}

TEST_F(ExperimentTest, ParasiticEventAfterTheProfileEndsIsReported) {
  const std::string path = variant("at = { value = 8, unit = \"s\" }", "at = { value = 12, unit = \"s\" }");
  const auto ds = problems(path);
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_EQ(ds[0].line, line_of(kExperiment, "at = { value = 8"));
  EXPECT_THAT(ds[0].message, HasSubstr("after the profile ends at 10 s"));
}

TEST_F(ExperimentTest, OverlappingParasiticEventsAreReported) {
  const std::string path = variant("until = { value = 4, unit = \"s\" }", "until = { value = 9, unit = \"s\" }");
  const auto ds = problems(path);
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_THAT(ds[0].message, HasSubstr("overlaps the one at 2 s"));
}

TEST_F(ExperimentTest, MissingReferencedFilesAreReported) {
  std::string text = kExperiment;
  text.replace(text.find("currents/flight.csv"), 19, "currents/missing.csv");
  text.replace(text.find("plans/plan.toml"), 15, "plans/nope.toml");
  const std::string path = write("experiments/e.toml", text);
  const auto ds = problems(path);
  ASSERT_EQ(ds.size(), 2u) << all(ds);
  EXPECT_EQ(ds[0].line, line_of(text, "currents/missing.csv"));
  EXPECT_THAT(ds[0].message, HasSubstr("current profile '../currents/missing.csv' does not exist"));
  EXPECT_THAT(ds[1].message, HasSubstr("flight plan '../plans/nope.toml' does not exist"));
}

TEST_F(ExperimentTest, ProfileAboveTheCurrentLimitIsReportedAtTheCsvLine) {
  const std::string path = variant("max_discharge_current = { value = 50, unit = \"A\" }",
                                   "max_discharge_current = { value = 25, unit = \"A\" }");
  const auto ds = problems(path);
  ASSERT_EQ(ds.size(), 2u) << all(ds);
  EXPECT_EQ(ds[0].file, (dir_ / "currents/flight.csv").string());
  EXPECT_EQ(ds[0].line, 52);  // header, then 0.0 .. 4.9 s; 5.0 s is the first at 30 A
  EXPECT_THAT(ds[0].message, HasSubstr("current_a = 30 A exceeds the experiment's max_discharge_current of 25 A"));
  EXPECT_THAT(ds[1].message, HasSubstr("50 more samples exceed max_discharge_current"));
}

TEST_F(ExperimentTest, BadReferencedFilesReportTheirOwnProblems) {
  write("currents/flight.csv", "time_s,current_a\n0,1\n0.1,x\n");
  const auto ds = problems(write("experiments/e.toml", kExperiment));
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_THAT(ds[0].message, HasSubstr("could not be loaded"));
  EXPECT_THAT(ds[0].message, HasSubstr("flight.csv:3"));
}

TEST_F(ExperimentTest, EveryProblemIsReportedAtOnce) {
  std::string text = kExperiment;
  text.replace(text.find("seed = 5"), 8, "seed = -1");
  text.replace(text.find("channel = 1"), 11, "chanel = 1");
  text.replace(text.find("load_bound_fraction = 0.3"), 25, "load_bound_fraction = 1.3");
  text.replace(text.find("batteries/pack.toml"), 19, "batteries/gone.toml");
  const auto ds = problems(write("experiments/e.toml", text));
  EXPECT_EQ(ds.size(), 5u) << all(ds);  // the misspelt key is also a missing 'channel'
  const std::string s = all(ds);
  for (const char* m : {"'seed' = -1", "unknown key 'chanel'", "missing key 'channel'", "load_bound_fraction",
                        "gone.toml"}) {
    EXPECT_THAT(s, HasSubstr(m));
  }
}

// Whether the rig has the channel and as many packs on it as the experiment
// models, and whether the relay bank can make a scheduled resistance, are
// checked with the rig file's and the bank's own code
// (drivers/stand/validate_stand.h; the bad corpus of tests/cli), not here.

TEST_F(ExperimentTest, FlightPlanIsLoadedAsAPlanNotOnlyAsToml) {
  write("plans/plan.toml", "[plan]\nname = \"test plan\"\n");
  const auto ds = problems(write("experiments/e.toml", kExperiment));
  ASSERT_FALSE(ds.empty());
  EXPECT_THAT(all(ds), HasSubstr("flight plan"));
  EXPECT_THAT(all(ds), HasSubstr("could not be loaded"));
}

TEST_F(ExperimentTest, CampaignThatListsItselfIsAChainNotARecursion) {
  const std::string path = write("experiments/c.toml", "[campaign]\nname = \"loop\"\nexperiments = [\"c.toml\"]\n");
  const auto loaded = read_plan(path);
  ASSERT_FALSE(loaded.ok());
  EXPECT_THAT(all(loaded.diagnostics), HasSubstr("c.toml includes "));
  EXPECT_THAT(all(loaded.diagnostics), HasSubstr("a campaign cannot list itself"));
}

TEST_F(ExperimentTest, HardwareStandTakesUris) {
  std::string text = kExperiment;
  text.replace(text.find("rig = \"../rigs/stand.toml\""), 26,
               "cycler = \"tcp://192.168.1.20:57570\"\nrelays = \"serial:///dev/ttyUSB0\"");
  text.replace(text.find("channel = 1\n"), 12,
               "channel = 1\n[[stand.relay]]\nrelay = 1\nresistance = { value = 10, unit = \"ohm\" }\n"
               "[[stand.relay]]\nrelay = 4\nresistance = { value = 5, unit = \"ohm\" }\n");
  auto loaded = read_experiment(write("experiments/hw.toml", text));
  ASSERT_TRUE(loaded.ok()) << all(loaded.diagnostics);
  EXPECT_EQ(loaded.value->stand.kind, StandSpec::Kind::kHardware);
  EXPECT_EQ(loaded.value->stand.cycler_uri, "tcp://192.168.1.20:57570");
  ASSERT_EQ(loaded.value->stand.relay_bank.size(), 2u);
  EXPECT_EQ(loaded.value->stand.relay_bank[1].relay, 4);
  const auto ds = problems(variant("rig = \"../rigs/stand.toml\"", "cycler = \"192.168.1.20\""));
  ASSERT_EQ(ds.size(), 3u) << all(ds);
  EXPECT_THAT(all(ds), HasSubstr("is not a URI"));
  EXPECT_THAT(all(ds), HasSubstr("needs its relay bank"));
  EXPECT_THAT(all(ds), HasSubstr("missing key 'relays'"));
  const auto both = problems(variant("rig = \"../rigs/stand.toml\"", "rig = \"../rigs/stand.toml\"\ncycler = \"tcp://h:1\""));
  ASSERT_EQ(both.size(), 1u) << all(both);
  EXPECT_THAT(both[0].message, HasSubstr("not both"));
}

TEST_F(ExperimentTest, SyntaxErrorIsReportedWithItsPosition) {
  const std::string path = variant("seed = 5", "seed = = 5");
  const auto ds = problems(path);
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_EQ(ds[0].line, 4);
}

TEST_F(ExperimentTest, SettingsJsonHoldsTheResolvedExperiment) {
  const auto loaded = read_experiment(write("experiments/e.toml", kExperiment));
  ASSERT_TRUE(loaded.ok());
  const auto j = nlohmann::json::parse(records::to_json(run_record(*loaded.value)));
  EXPECT_EQ(j["name"], "t-nominal");
  EXPECT_DOUBLE_EQ(j["parasitic"][1]["resistance_ohm"].get<double>(), 5.0);
  EXPECT_DOUBLE_EQ(j["safety"]["watchdog_s"].get<double>(), 2.0);
  EXPECT_DOUBLE_EQ(j["battery"]["packs"][1]["R_s_ohm"].get<double>(), 0.025);
}

// What the guardian does to the cycler channel when the controller dies:
// "stop" unless the file says "play_on", recorded with the run's settings;
// anything else is refused at its line.
TEST_F(ExperimentTest, OnControllerLossIsStopUnlessPlayOnAndIsRecordedWithTheRun) {
  const auto plain = read_experiment(write("experiments/e.toml", kExperiment));
  ASSERT_TRUE(plain.ok());
  EXPECT_FALSE(plain.value->safety.play_on_controller_loss);
  EXPECT_EQ(nlohmann::json::parse(records::to_json(run_record(*plain.value)))["safety"]["on_controller_loss"], "stop");

  const std::string wd = "watchdog = { value = 2, unit = \"s\" }\n";
  const auto play = read_experiment(variant(wd, wd + "on_controller_loss = \"play_on\"\n", "play.toml"));
  ASSERT_TRUE(play.ok());
  EXPECT_TRUE(play.value->safety.play_on_controller_loss);
  EXPECT_EQ(nlohmann::json::parse(records::to_json(run_record(*play.value)))["safety"]["on_controller_loss"], "play_on");

  const std::string bad = variant(wd, wd + "on_controller_loss = \"pause\"\n", "bad.toml");
  const auto ds = problems(bad);
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_EQ(ds[0].file, bad);
  EXPECT_EQ(ds[0].line, line_of(kExperiment, "watchdog = {") + 1);
  EXPECT_THAT(ds[0].message, HasSubstr("'on_controller_loss' = \"pause\": expected \"stop\""));
}

TEST_F(ExperimentTest, CampaignListsExperimentsInOrder) {
  write("experiments/a.toml", kExperiment);
  std::string b = kExperiment;
  b.replace(b.find("t-nominal"), 9, "t-other");
  write("experiments/b.toml", b);
  const std::string path =
      write("experiments/c.toml", "[campaign]\nname = \"pair\"\nexperiments = [\"b.toml\", \"a.toml\"]\n");
  const auto loaded = read_plan(path);
  ASSERT_TRUE(loaded.ok()) << all(loaded.diagnostics);
  EXPECT_FALSE(loaded.value->single_experiment);
  ASSERT_EQ(loaded.value->experiments.size(), 2u);
  EXPECT_EQ(loaded.value->experiments[0].name, "t-other");
  EXPECT_EQ(loaded.value->experiments[1].name, "t-nominal");
}

TEST_F(ExperimentTest, CampaignReportsProblemsInItsExperimentsWithTheirOwnFile) {
  const std::string bad = variant("seed = 5", "seed = 5\nextra = 1", "bad.toml");
  const std::string path =
      write("experiments/c.toml", "[campaign]\nname = \"x\"\nexperiments = [\"bad.toml\", \"absent.toml\"]\n");
  const auto ds = read_plan(path).diagnostics;
  ASSERT_EQ(ds.size(), 2u) << all(ds);
  EXPECT_EQ(ds[0].file, path);
  EXPECT_EQ(ds[0].line, 3);
  EXPECT_THAT(ds[0].message, HasSubstr("'absent.toml' does not exist"));
  EXPECT_EQ(ds[1].file, bad);
  EXPECT_THAT(ds[1].message, HasSubstr("unknown key 'extra'"));
}

TEST_F(ExperimentTest, CampaignVariesOneSettingOverABaseExperiment) {
  write("experiments/base.toml", kExperiment);
  const std::string path = write("experiments/sweep.toml", R"([campaign]
name = "sweep"
base = "base.toml"
[campaign.vary]
parasitic_resistance = ["none", { value = 10, unit = "ohm" }, { value = 500, unit = "mohm" }]
parasitic_at = { value = 3, unit = "s" }
)");
  const auto loaded = read_plan(path);
  ASSERT_TRUE(loaded.ok()) << all(loaded.diagnostics);
  const auto& runs = loaded.value->experiments;
  ASSERT_EQ(runs.size(), 3u);
  EXPECT_TRUE(runs[0].parasitic.empty());
  EXPECT_EQ(runs[0].name, "t-nominal-no-rp");
  ASSERT_EQ(runs[2].parasitic.size(), 1u);
  EXPECT_DOUBLE_EQ(runs[2].parasitic[0].resistance_ohm, 0.5);
  EXPECT_DOUBLE_EQ(runs[2].parasitic[0].at_s, 3);
  EXPECT_EQ(runs[1].name, "t-nominal-rp10");
  EXPECT_EQ(runs[1].variation, "parasitic_resistance = 10 ohm at 3 s");
  EXPECT_EQ(runs[1].text, kExperiment);  // the base file's text, with the variation beside it
}

TEST_F(ExperimentTest, CampaignVariationErrorsAreReported) {
  write("experiments/base.toml", kExperiment);
  const std::string path = write("experiments/sweep.toml", R"([campaign]
name = "sweep"
base = "base.toml"
[campaign.vary]
parasitic_resistance = ["none", 10]
parasitic_at = { value = 30, unit = "s" }
)");
  const auto ds = read_plan(path).diagnostics;
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_THAT(ds[0].message, HasSubstr("within the base experiment's profile"));
  const std::string path2 = write("experiments/sweep2.toml", R"([campaign]
name = "sweep"
base = "base.toml"
[campaign.vary]
seed = [1, -2]
initial_soc = [0.5]
)");
  const auto ds2 = read_plan(path2).diagnostics;
  ASSERT_EQ(ds2.size(), 1u) << all(ds2);
  EXPECT_THAT(ds2[0].message, HasSubstr("exactly one of"));
}

TEST_F(ExperimentTest, FileThatIsNeitherIsRefused) {
  const auto ds = read_plan(write("experiments/x.toml", "[something]\na = 1\n")).diagnostics;
  ASSERT_EQ(ds.size(), 1u);
  EXPECT_THAT(ds[0].message, HasSubstr("neither an experiment"));
  EXPECT_THROW(load_plan(dir_.string() + "/experiments/x.toml"), InputError);
}

TEST_F(ExperimentTest, ACampaignRunsInParallelOnTheChannelsItListsAndTheRigItNames) {
  write("experiments/a.toml", kExperiment);
  std::string b = kExperiment;
  b.replace(b.find("t-nominal"), 9, "t-other");
  write("experiments/b.toml", b);
  write("experiments/c2.toml", kExperiment);
  const std::string path = write("experiments/c.toml",
                                 "[campaign]\nname = \"at once\"\nexperiments = [\"a.toml\", \"b.toml\", \"c2.toml\"]\n"
                                 "parallel = true\nchannels = [3, 1]\nrig = \"../rigs/stand.toml\"\n");
  const auto loaded = read_plan(path);
  ASSERT_TRUE(loaded.ok()) << all(loaded.diagnostics);
  const Campaign& c = *loaded.value;
  EXPECT_TRUE(c.parallel);
  EXPECT_EQ(c.channels, (std::vector<int>{3, 1}));
  EXPECT_EQ(fs::path(c.rig_path).filename(), "stand.toml");
  ASSERT_EQ(c.experiments.size(), 3u);
  // Each one's first channel, in the order of the list; every one on the campaign's rig.
  EXPECT_EQ(c.experiments[0].stand.channel, 3);
  EXPECT_EQ(c.experiments[1].stand.channel, 1);
  EXPECT_EQ(c.experiments[2].stand.channel, 3);
  for (const auto& e : c.experiments) {
    EXPECT_EQ(e.stand.kind, StandSpec::Kind::kSimulatedRig);
    EXPECT_EQ(e.stand.rig_path, c.rig_path);
  }
}

TEST_F(ExperimentTest, ParallelCampaignMistakesAreReportedAtTheirLine) {
  write("experiments/a.toml", kExperiment);
  std::string b = kExperiment;
  b.replace(b.find("t-nominal"), 9, "t-other");
  write("experiments/b.toml", b);
  const std::string head = "[campaign]\nname = \"x\"\nexperiments = [\"a.toml\", \"b.toml\"]\n";
  // Two on one channel, with no list to schedule them onto.
  auto ds = read_plan(write("experiments/c.toml", head + "parallel = true\n")).diagnostics;
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_THAT(ds[0].message, HasSubstr("t-nominal and t-other both run on channel 1"));
  ds = read_plan(write("experiments/c.toml", head + "channels = [1, 2, 1]\n")).diagnostics;
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_EQ(ds[0].line, 4);
  EXPECT_THAT(ds[0].message, HasSubstr("channel 1 is listed twice"));
  ds = read_plan(write("experiments/c.toml", head + "channels = [0]\n")).diagnostics;
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_THAT(ds[0].message, HasSubstr("channel number from 1"));
  ds = read_plan(write("experiments/c.toml", head + "channels = []\n")).diagnostics;
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_THAT(ds[0].message, HasSubstr("non-empty list"));
  ds = read_plan(write("experiments/c.toml", head + "parallel = \"yes\"\n")).diagnostics;
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  ds = read_plan(write("experiments/c.toml", head + "rig = \"../rigs/absent.toml\"\n")).diagnostics;
  ASSERT_EQ(ds.size(), 1u) << all(ds);
  EXPECT_THAT(ds[0].message, HasSubstr("absent.toml"));
}

TEST(ChannelList, RangesAndListsInTheOrderGiven) {
  EXPECT_EQ(parse_channel_list("1-4", "--channels"), (std::vector<int>{1, 2, 3, 4}));
  EXPECT_EQ(parse_channel_list("7,1,3-4", "--channels"), (std::vector<int>{7, 1, 3, 4}));
  EXPECT_EQ(parse_channel_list("12", "--channels"), (std::vector<int>{12}));
  for (const char* bad : {"", "0", "2-1", "1,,2", "a", "1-", "-3", "1,2,1", "1-3,2", "99999"}) {
    try {
      parse_channel_list(bad, "--channels");
      ADD_FAILURE() << "'" << bad << "' was taken";
    } catch (const InputError& e) {
      EXPECT_THAT(e.what(), HasSubstr(fmt::format("--channels '{}'", bad)));
    }
  }
}

TEST_F(ExperimentTest, OneExperimentOnSeveralChannelsBecomesARunOnEach) {
  auto loaded = read_plan(write("experiments/a.toml", kExperiment));
  ASSERT_TRUE(loaded.ok()) << all(loaded.diagnostics);
  Campaign c = *loaded.value;
  schedule_on_channels(c, {2, 5});
  EXPECT_FALSE(c.single_experiment);
  EXPECT_TRUE(c.parallel);
  ASSERT_EQ(c.experiments.size(), 2u);
  EXPECT_EQ(c.experiments[0].stand.channel, 2);
  EXPECT_EQ(c.experiments[1].stand.channel, 5);
  EXPECT_EQ(c.experiments[1].variation, "channel 5");
  EXPECT_EQ(c.experiments[1].name, "t-nominal");
  EXPECT_THROW(schedule_on_channels(c, {}), InputError);
  EXPECT_THROW(schedule_on_channels(c, {1, 1}), InputError);
}

// The shipped experiments reference the rig, profile and flight plan other
// parts of the project provide; once those exist, every shipped file must validate.
TEST(ShippedExperiments, ValidateWhenTheirReferencedFilesExist) {
  const std::string root = HILSTAND_SOURCE_DIR;
  for (const char* f : {"profiles/rigs/edge540-stand.toml", "profiles/currents/edge540-sample-b12.csv",
                        "profiles/flightplans/edge540-sample.toml"}) {
    if (!fs::exists(root + "/" + f)) GTEST_SKIP() << f << " is not there yet";
  }
  const auto campaign = read_plan(root + "/experiments/paper-campaign.toml");
  ASSERT_TRUE(campaign.ok()) << all(campaign.diagnostics);
  ASSERT_EQ(campaign.value->experiments.size(), 4u);
  const double expected_rp[] = {0, 10, 5, 1};
  for (std::size_t i = 0; i < 4; ++i) {
    const Experiment& e = campaign.value->experiments[i];
    if (i == 0) {
      EXPECT_TRUE(e.parasitic.empty());
    } else {
      ASSERT_EQ(e.parasitic.size(), 1u) << e.name;
      EXPECT_DOUBLE_EQ(e.parasitic[0].resistance_ohm, expected_rp[i]);
      EXPECT_DOUBLE_EQ(e.parasitic[0].at_s, 200);
    }
    EXPECT_DOUBLE_EQ(e.profile.end_s(), 810);
    EXPECT_DOUBLE_EQ(e.safety.pack_min_voltage_v, 17);
  }
}

}  // namespace
}  // namespace hilstand::experiments

namespace hilstand::experiments {
namespace {

// The shipped paper experiment replays the sample flight the prognoser
// predicts with: no warning. A 600 s constant current against the same 810 s
// plan is too short; the flight's profile at twice its current has too much
// energy. Each is said, with its numbers.
TEST(ReplayWarnings, AProfileThatIsNotThePlansFlightIsSaid) {
  const Loaded<Experiment> paper = read_experiment(std::string(HILSTAND_SOURCE_DIR) + "/experiments/paper-nominal.toml");
  ASSERT_TRUE(paper.ok()) << all(paper.diagnostics);
  EXPECT_TRUE(replay_warnings(*paper.value).empty());

  Experiment short_run = *paper.value;
  std::vector<double> t, i;
  for (int k = 0; k <= 6000; ++k) {
    t.push_back(0.1 * k);
    i.push_back(20.0);
  }
  short_run.profile.time_s = t;
  short_run.profile.value = i;
  const auto w = replay_warnings(short_run);
  ASSERT_EQ(w.size(), 1u);  // about the flight's energy, in the bounds
  EXPECT_THAT(w[0], ::testing::HasSubstr("lasts 600.0 s and the flight plan the prognoser predicts with 810.0 s"));

  Experiment doubled = *paper.value;
  for (double& v : doubled.profile.value) v *= 2;
  const auto d = replay_warnings(doubled);
  ASSERT_EQ(d.size(), 1u);
  EXPECT_THAT(d[0], ::testing::HasSubstr("Wh from the string"));
  EXPECT_THAT(d[0], ::testing::HasSubstr("outside its bounds (-30 % / +30 %)"));
  // Half the current: too little.
  Experiment halved = *paper.value;
  for (double& v : halved.profile.value) v *= 0.5;
  ASSERT_EQ(replay_warnings(halved).size(), 1u);
  EXPECT_THAT(replay_warnings(halved)[0], ::testing::HasSubstr("outside its bounds"));
}

// Procedures: [procedure] instead of [profile], steps with stop conditions.
constexpr const char* kProcedure = R"([procedure]

[[procedure.step]]
name = "discharge"
kind = "current"
current = { value = 3.25, unit = "A" }
until_pack_voltage_below = { value = 17.2, unit = "V" }
duration = { value = 3, unit = "h" }

[[procedure.step]]
kind = "rest"
duration = { value = 30, unit = "min" }

[[procedure.step]]
name = "train"
kind = "loop"
repeat = 3
until_charge = { value = 2, unit = "Ah" }

  [[procedure.step.step]]
  name = "pulse"
  kind = "pulses"
  high = { value = 20, unit = "A" }
  high_duration = { value = 10, unit = "s" }
  low_duration = { value = 20, unit = "s" }
  count = 2

  [[procedure.step.step]]
  name = "hold"
  kind = "power"
  power = { value = 200, unit = "W" }
  duration = { value = 60, unit = "s" }

[[procedure.step]]
name = "flight"
kind = "profile"
file = "../currents/flight.csv"
)";

std::string procedure_text(const std::string& procedure = kProcedure) {
  std::string text = kExperiment;
  const std::string profile = "[profile]\ncurrent = \"../currents/flight.csv\"\n";
  text.replace(text.find(profile), profile.size(), procedure);
  return text;
}

TEST_F(ExperimentTest, ProcedureStepsAreReadInOrderWithLoopsUnrolled) {
  const std::string path = write("experiments/p.toml", procedure_text());
  const auto loaded = read_experiment(path);
  ASSERT_TRUE(loaded.ok()) << all(loaded.diagnostics);
  const Experiment& e = *loaded.value;
  ASSERT_TRUE(e.procedure.has_value());
  EXPECT_TRUE(e.profile.time_s.empty());
  const auto& steps = e.procedure->steps;
  ASSERT_EQ(steps.size(), 2u + 3 * 2 + 1);
  EXPECT_EQ(steps[0].name, "discharge");
  EXPECT_EQ(steps[0].kind, ProcedureStep::Kind::kCurrent);
  EXPECT_DOUBLE_EQ(steps[0].current_a, 3.25);
  ASSERT_EQ(steps[0].until.size(), 2u);
  EXPECT_EQ(steps[0].until[0].kind, StopCondition::Kind::kDuration);
  EXPECT_DOUBLE_EQ(steps[0].until[0].value, 3 * 3600.0);
  EXPECT_EQ(steps[0].until[1].kind, StopCondition::Kind::kPackVoltageBelow);
  EXPECT_DOUBLE_EQ(steps[0].until[1].value, 17.2);
  EXPECT_EQ(steps[1].name, "step 2");  // unnamed: its place
  EXPECT_DOUBLE_EQ(steps[1].until[0].value, 1800.0);
  EXPECT_EQ(steps[2].name, "pulse (pass 1 of 3)");
  EXPECT_EQ(steps[2].kind, ProcedureStep::Kind::kPulses);
  EXPECT_DOUBLE_EQ(steps[2].high_a, 20.0);
  EXPECT_DOUBLE_EQ(steps[2].low_a, 0.0);
  EXPECT_EQ(steps[2].count, 2);
  EXPECT_EQ(steps[3].name, "hold (pass 1 of 3)");
  EXPECT_DOUBLE_EQ(steps[3].power_w, 200.0);
  EXPECT_EQ(steps[7].name, "hold (pass 3 of 3)");
  ASSERT_EQ(e.procedure->loops.size(), 1u);
  const ProcedureLoop& loop = e.procedure->loops[0];
  EXPECT_EQ(loop.name, "train");
  EXPECT_EQ(loop.first_step, 2u);
  EXPECT_EQ(loop.end_step, 8u);
  ASSERT_EQ(loop.until.size(), 1u);
  EXPECT_DOUBLE_EQ(loop.until[0].value, 2 * 3600.0);
  for (std::size_t k = 2; k < 8; ++k) EXPECT_EQ(steps[k].loops, std::vector<std::size_t>{0});
  EXPECT_TRUE(steps[8].loops.empty());
  EXPECT_EQ(steps[8].kind, ProcedureStep::Kind::kProfile);
  EXPECT_DOUBLE_EQ(steps[8].profile_time_s.front(), 0.0);
  EXPECT_DOUBLE_EQ(steps[8].profile_time_s.back(), 10.0);
  // The longest it can last: every step's bound.
  EXPECT_DOUBLE_EQ(planned_duration_s(e), 3 * 3600.0 + 1800.0 + 3 * (60.0 + 60.0) + 10.0);
  // The flight plan is still there when given; recorded with the run.
  const auto j = nlohmann::json::parse(records::to_json(run_record(e)));
  EXPECT_EQ(j["procedure"]["steps"].size(), steps.size());
  EXPECT_EQ(j["procedure"]["steps"][0]["until"][1], "pack voltage <= 17.2 V");
}

TEST_F(ExperimentTest, AProcedureNeedsNoFlightPlan) {
  std::string text = procedure_text();
  const std::string plan = "[flight_plan]\nfile = \"../plans/plan.toml\"\n";
  text.replace(text.find(plan), plan.size(), "");
  const auto loaded = read_experiment(write("experiments/p.toml", text));
  ASSERT_TRUE(loaded.ok()) << all(loaded.diagnostics);
  EXPECT_TRUE(loaded.value->flight_plan_path.empty());
  EXPECT_TRUE(replay_warnings(*loaded.value).empty());
}

TEST_F(ExperimentTest, ProcedureMistakesAreReportedAtTheirStep) {
  struct Case {
    std::string from, to, expected;
  };
  const std::vector<Case> cases = {
      {"kind = \"rest\"\nduration = { value = 30, unit = \"min\" }", "kind = \"rest\"",
       "step 'step 2': give it a 'duration'"},
      {"kind = \"rest\"", "kind = \"nap\"", "kind = \"nap\" is not a step"},
      {"current = { value = 3.25, unit = \"A\" }", "current = { value = 80, unit = \"A\" }",
       "'current' = 80 A is outside the experiment's limits"},
      {"until_pack_voltage_below = { value = 17.2, unit = \"V\" }",
       "until_pack_voltage_below = { value = 16.9, unit = \"V\" }", "the cut-off ends the run first"},
      {"repeat = 3", "repeat = 0", "'repeat' = 0 is out of range"},
      {"power = { value = 200, unit = \"W\" }", "power = { value = 2000, unit = \"W\" }",
       "draws up to 58.82 A at the cut-off"},
      {"count = 2", "count = 2\n  colour = \"red\"", "unknown key 'colour' for kind = \"pulses\""},
      {"file = \"../currents/flight.csv\"\n", "file = \"../currents/missing.csv\"\n", "does not exist"},
  };
  for (const auto& c : cases) {
    std::string text = procedure_text();
    const auto at = text.find(c.from);
    ASSERT_NE(at, std::string::npos) << c.from;
    text.replace(at, c.from.size(), c.to);
    const std::string path = write("experiments/bad.toml", text);
    const auto d = problems(path);
    ASSERT_FALSE(d.empty()) << c.expected;
    EXPECT_THAT(all(d), HasSubstr(c.expected));
    EXPECT_THAT(all(d), HasSubstr(path + ":"));
    EXPECT_GT(d.front().line, 0) << c.expected;
  }
}

TEST_F(ExperimentTest, ProfileAndProcedureTogetherAreRefused) {
  std::string text = procedure_text() + "\n[profile]\ncurrent = \"../currents/flight.csv\"\n";
  EXPECT_THAT(all(problems(write("experiments/both.toml", text))), HasSubstr("both [profile] and [procedure]"));
}

TEST_F(ExperimentTest, ShippedCharacterizationFilesAreValid) {
  for (const char* f : {"characterize-low-current.toml", "characterize-pulses.toml", "characterize-campaign.toml"}) {
    const auto loaded = read_plan(std::string(HILSTAND_SOURCE_DIR) + "/experiments/" + f);
    EXPECT_TRUE(loaded.ok()) << f << "\n" << all(loaded.diagnostics);
  }
}

// A flight log as the prognoser's demand: [flight_plan] recorded.
TEST_F(ExperimentTest, ARecordedProfileCanBeTheDemandAndIsSetAgainstTheReplay) {
  const std::string plan = "[flight_plan]\nfile = \"../plans/plan.toml\"\n";
  {
    const auto loaded = read_experiment(variant(plan, "[flight_plan]\nrecorded = \"../currents/flight.csv\"\n"));
    ASSERT_TRUE(loaded.ok()) << all(loaded.diagnostics);
    EXPECT_TRUE(loaded.value->flight_plan_path.empty());
    EXPECT_EQ(loaded.value->recorded_demand.time_s.size(), 101u);
    EXPECT_TRUE(replay_warnings(*loaded.value).empty());  // the replay is its own demand
    const auto j = nlohmann::json::parse(records::to_json(run_record(*loaded.value)));
    EXPECT_EQ(j["recorded_demand_path"], loaded.value->recorded_demand_path);
  }
  {
    // A demand half as long as the replay is said, as a plan's would be.
    std::string csv = "time_s,power_w\n";
    for (int i = 0; i <= 50; ++i) csv += fmt::format("{:.1f},800\n", i * 0.1);
    write("currents/short.csv", csv);
    const auto loaded = read_experiment(variant(plan, "[flight_plan]\nrecorded = \"../currents/short.csv\"\n"));
    ASSERT_TRUE(loaded.ok()) << all(loaded.diagnostics);
    const auto w = replay_warnings(*loaded.value);
    ASSERT_FALSE(w.empty());
    EXPECT_THAT(w.front(), HasSubstr("5"));
  }
  EXPECT_THAT(all(problems(variant(plan, "[flight_plan]\nfile = \"../plans/plan.toml\"\nrecorded = \"../currents/flight.csv\"\n"))),
              HasSubstr("not both"));
  EXPECT_THAT(all(problems(variant(plan, "[flight_plan]\nrecorded = \"../currents/none.csv\"\n"))),
              HasSubstr("recorded demand profile"));
}

}  // namespace
}  // namespace hilstand::experiments
