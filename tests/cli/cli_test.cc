// The command line as a user meets it: build/bin/hilstand run as a process,
// its exit status and what it prints, on files written into a temp dir.

#include <sys/wait.h>
#include <unistd.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "support/shell_command.h"

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

using Result = hilstand::testing::CommandResult;

Result run(const std::string& args) {
  return hilstand::testing::run_shell(std::string(HILSTAND_BINARY_DIR) + "/bin/hilstand " + args);
}

std::string source(const std::string& rel) { return std::string(HILSTAND_SOURCE_DIR) + "/" + rel; }

class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("hilstand-cli-" + std::to_string(::getpid()) + "-" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string write(const std::string& name, const std::string& text) {
    const auto path = (dir_ / name).string();
    std::ofstream(path) << text;
    return path;
  }
  fs::path dir_;
};

TEST_F(Cli, SimulateWritesTheTableAndStopsAtTheCutoff) {
  std::string profile = "time_s,current_a\n";
  for (int k = 0; k <= 36000; ++k) profile += std::to_string(k * 0.1) + ",60\n";
  const auto csv = write("p.csv", profile);
  const auto out = (dir_ / "sim.csv").string();
  const auto r = run("simulate --battery " + source("profiles/batteries/edge540-pack.toml") + " --profile " + csv +
                     " --cutoff-v 17 --out " + out);
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("reached the 17.000 V cut-off"));
  std::ifstream in(out);
  std::string header;
  std::getline(in, header);
  EXPECT_EQ(header, "time_s,current_a,voltage_v,soc");
}

TEST_F(Cli, SimulateRejectsABadProfileWithItsLine) {
  const auto csv = write("bad.csv", "time_s,current_a\n0,1\n0.1,x\n0.2,1\n");
  const auto r = run("simulate --battery " + source("profiles/batteries/edge540-pack.toml") + " --profile " + csv);
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.output, HasSubstr("bad.csv:3: column 'current_a': 'x' is not a finite number"));
}

TEST_F(Cli, SimulateRejectsABadBatteryFileWithItsLine) {
  const auto bat = write("b.toml", "[battery]\nname = \"x\"\nsource = \"y\"\n[parameters]\nq_max = 5\n");
  const auto csv = write("p.csv", "time_s,current_a\n0,1\n0.1,1\n");
  const auto r = run("simulate --battery " + bat + " --profile " + csv);
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.output, HasSubstr("b.toml:5:"));
  EXPECT_THAT(r.output, HasSubstr("'q_max'"));
}

TEST_F(Cli, EstimateRunsOnRecordedDataAndReportsBadRows) {
  // A short discharge of the real model, then the estimator on it.
  std::string profile = "time_s,current_a\n";
  for (int k = 0; k <= 3000; ++k) profile += std::to_string(k * 0.1) + ",20\n";
  const auto csv = write("p.csv", profile);
  const auto sim = (dir_ / "sim.csv").string();
  ASSERT_EQ(run("simulate --battery " + source("profiles/batteries/edge540-pack.toml") + " --profile " + csv +
                " --out " + sim).status, 0);
  const auto est = (dir_ / "est.csv").string();
  const auto r = run("estimate --battery " + source("profiles/batteries/edge540-pack.toml") + " --data " + sim +
                     " --current-applies-forward --soc0 0.8 --out " + est);
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("final SOC"));
  const auto bad = write("bad.csv", "time_s,current_a,voltage_v\n0,1,20\n0.1,1\n");
  const auto rb = run("estimate --battery " + source("profiles/batteries/edge540-pack.toml") + " --data " + bad);
  EXPECT_EQ(rb.status, 2);
  EXPECT_THAT(rb.output, HasSubstr("bad.csv:3:"));
}

// One discharge written as hilstand, an Arbin export (discharge negative, a
// date column) and a Maccor text export (preamble, a clock, the current
// without sign and its C/D state) estimates the same, and prognose reads the
// Maccor file as a one-pack run.
TEST_F(Cli, EstimateAndPrognoseReadALabsExportsAsHilstandsOwnFiles) {
  std::string profile = "time_s,current_a\n";
  for (int k = 0; k <= 3000; ++k) profile += std::to_string(k * 0.1) + (k < 2500 ? ",20\n" : ",-5\n");
  const auto csv = write("p.csv", profile);
  const auto sim = (dir_ / "sim.csv").string();
  ASSERT_EQ(run("simulate --battery " + source("profiles/batteries/edge540-pack.toml") + " --profile " + csv +
                " --out " + sim).status, 0);
  std::ifstream in(sim);
  std::string line;
  std::getline(in, line);  // time_s,current_a,voltage_v,soc
  std::string arbin = "Data_Point,Test_Time(s),Date_Time,Current(A),Voltage(V)\n";
  std::string maccor = "Today's Date:\t15 December 2026\nFilename:\tX\tTester Channel:\t1\n"
                       "Rec#\tCyc#\tTestTime\tAmps\tVolts\tState\t\n";
  int rec = 0;
  while (std::getline(in, line)) {
    double t = 0, i = 0, v = 0, soc = 0;
    ASSERT_EQ(std::sscanf(line.c_str(), "%lf,%lf,%lf,%lf", &t, &i, &v, &soc), 4) << line;
    ++rec;
    char clock[64];
    const int whole = static_cast<int>(t);
    std::snprintf(clock, sizeof clock, "0d %02d:%02d:%.4f", whole / 3600, (whole / 60) % 60, t - 60 * (whole / 60));
    char a_row[160], m_row[160];
    std::snprintf(a_row, sizeof a_row, "%d,%.10g,12/10/2026 09:00:00,%.10g,%.10g\n", rec, t, -i, v);
    std::snprintf(m_row, sizeof m_row, "%d\t0\t%s\t%.10g\t%.10g\t%s\t\n", rec, clock, std::abs(i), v,
                  i > 0 ? "D" : i < 0 ? "C" : "R");
    arbin += a_row;
    maccor += m_row;
  }
  const auto arbin_path = write("arbin.csv", arbin);
  const auto maccor_path = write("maccor.txt", maccor);
  auto final_soc = [&](const std::string& data) {
    const auto r = run("estimate --battery " + source("profiles/batteries/edge540-pack.toml") + " --data " + data +
                       " --current-applies-forward --soc0 0.8 --out " + (dir_ / "est.csv").string());
    EXPECT_EQ(r.status, 0) << r.output;
    const auto at = r.output.find("final SOC");
    return std::make_pair(at == std::string::npos ? std::string("(none)") : r.output.substr(at, 30), r.output);
  };
  const auto own = final_soc(sim);
  const auto from_arbin = final_soc(arbin_path);
  const auto from_maccor = final_soc(maccor_path);
  EXPECT_NE(own.first, "(none)");
  EXPECT_EQ(from_arbin.first, own.first) << from_arbin.second;
  EXPECT_EQ(from_maccor.first, own.first) << from_maccor.second;
  EXPECT_THAT(from_arbin.second, HasSubstr("Arbin export"));
  EXPECT_THAT(from_arbin.second, HasSubstr("discharge is negative in the file (Arbin's convention)"));
  EXPECT_THAT(from_maccor.second, HasSubstr("header on line 3 after 2 lines of preamble"));
  EXPECT_THAT(from_maccor.second, HasSubstr("the current's sign from column 'State'"));

  const auto p = run("prognose --battery " + source("profiles/batteries/edge540-pack.toml") + " --plan " +
                     source("profiles/flightplans/edge540-sample.toml") + " --data " + maccor_path +
                     " --samples 0 --out " + (dir_ / "prog.csv").string());
  EXPECT_EQ(p.status, 0) << p.output;
  EXPECT_THAT(p.output, HasSubstr("(1 packs)"));
  EXPECT_THAT(p.output, HasSubstr("the battery's current stands for it"));
  // A file that names its columns otherwise, chosen by hand.
  const auto odd = write("odd.csv", "Elapsed,I_meas,U\n0,20000,20\n0.1,20000,19.9\n0.2,20000,19.8\n");
  const auto ro = run("estimate --battery " + source("profiles/batteries/edge540-pack.toml") + " --data " + odd +
                      " --columns \"time=Elapsed:s,current=I_meas:mA,voltage=U:V\"");
  EXPECT_EQ(ro.status, 0) << ro.output;
  EXPECT_THAT(ro.output, HasSubstr("current: column 'I_meas' (chosen with --columns), in mA"));
}

// What the reader makes of a file, shown before it is used; a bad file is refused at its line.
TEST_F(Cli, InspectShowsWhatARecordedDataFileHolds) {
  const auto r = run("inspect " + source("tests/data/samples/maccor.txt"));
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("Maccor text export, 10 rows from line 5 to 14"));
  EXPECT_THAT(r.output, HasSubstr("the current's sign from column 'State'"));
  EXPECT_THAT(r.output, HasSubstr("median step 1 s"));
  EXPECT_THAT(r.output, HasSubstr("          -1 .. 2            A (discharge positive)"));  // the current's range
  const auto bad = write("bad.csv", "time_s,current_a\n0,1\n1,oops\n");
  const auto rb = run("inspect " + bad);
  EXPECT_EQ(rb.status, 2);
  EXPECT_THAT(rb.output, HasSubstr("bad.csv:3: column 'current_a': 'oops' is not a finite number"));
}

TEST_F(Cli, ValidateReportsEveryProblemWithFileLineAndColumn) {
  const auto exp = write("e.toml", "[experiment]\nname = \"x\"\nbogus = 1\n[stand]\nrig = \"missing.toml\"\n");
  const auto r = run("validate " + exp);
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.output, HasSubstr("e.toml:3:1: unknown key 'bogus'"));
  EXPECT_THAT(r.output, HasSubstr("missing.toml"));
}

TEST_F(Cli, ValidateAcceptsTheShippedCampaign) {
  const auto r = run("validate " + source("experiments/paper-campaign.toml"));
  EXPECT_EQ(r.status, 0) << r.output;
}

TEST_F(Cli, RunOfAnInvalidFileWritesNothing) {
  const auto exp = write("e.toml", "[experiment]\nname = \"x\"\n");
  const auto db = (dir_ / "r.db").string();
  const auto r = run("run " + exp + " --db " + db);
  EXPECT_EQ(r.status, 2);
  EXPECT_FALSE(fs::exists(db));
}

TEST_F(Cli, ProbeSaysClearlyWhenNothingAnswers) {
  const auto r = run("probe tcp://127.0.0.1:1 --timeout-ms 200 --attempts 1");
  EXPECT_NE(r.status, 0);
  EXPECT_THAT(r.output, HasSubstr("tcp://127.0.0.1:1"));
}

TEST_F(Cli, MalformedUriIsAClearError) {
  const auto r = run("probe tcp://nohostport");
  EXPECT_NE(r.status, 0);
  EXPECT_THAT(r.output, HasSubstr("tcp://nohostport"));
}

TEST_F(Cli, ProbeOfAnExperimentThatDoesNotValidateProbesNothing) {
  const auto exp = write("e.toml", "[experiment]\nname = \"x\"\n");
  const auto r = run("probe " + exp);
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.output, HasSubstr("nothing was probed"));
  EXPECT_THAT(r.output, ::testing::Not(HasSubstr("OK ")));
}

TEST_F(Cli, QueryOnAMissingDatabaseIsRefused) {
  const auto r = run("query --db " + (dir_ / "none.db").string() + " \"SELECT 1\"");
  EXPECT_EQ(r.status, 2);
  EXPECT_FALSE(fs::exists(dir_ / "none.db"));
}

TEST_F(Cli, UnknownSubcommandOrOptionIsAUsageError) {
  EXPECT_NE(run("frobnicate").status, 0);
  const auto r = run("simulate --battery " + source("profiles/batteries/edge540-pack.toml") +
                     " --profile " + source("profiles/currents/edge540-sample-b12.csv") + " --no-such-option");
  EXPECT_NE(r.status, 0);
  EXPECT_THAT(r.output, HasSubstr("no-such-option"));
}

// --- Trust nothing from outside: every file a run reads, checked before anything is energised ---

// The bad-file corpus: one file per problem, its first line "# expect: <part of the message>",
// its last "# at: <file>:<line>", where the problem is reported (the file named
// relative to tests/cli/data/bad), or "# at: none (why no line exists)".
// Files under parts/ are what they name, not entries of their own.
std::string bad(const std::string& name) { return source("tests/cli/data/bad/" + name); }

struct BadFile {
  std::string path;
  std::string expected;
  std::string at;  // "<file>:<line>", "none ...", or empty when the tag is missing
};

std::vector<BadFile> bad_corpus() {
  std::vector<BadFile> files;
  for (const auto& entry : fs::directory_iterator(source("tests/cli/data/bad"))) {
    if (!entry.is_regular_file() || entry.path().extension() != ".toml") continue;
    std::ifstream in(entry.path());
    std::string first, line, at;
    std::getline(in, first);
    while (std::getline(in, line)) {
      if (line.rfind("# at: ", 0) == 0) at = line.substr(6);
    }
    const std::string tag = "# expect: ";
    if (first.rfind(tag, 0) == 0) files.push_back({entry.path().string(), first.substr(tag.size()), at});
  }
  std::sort(files.begin(), files.end(), [](const BadFile& a, const BadFile& b) { return a.path < b.path; });
  return files;
}

// Only what a terminal shows as text: no escape sequences, no binary bytes.
bool printable(const std::string& s) {
  return std::all_of(s.begin(), s.end(), [](char c) {
    const auto u = static_cast<unsigned char>(c);
    return u == '\n' || (u >= 0x20 && u < 0x7f);
  });
}

TEST_F(Cli, EveryFileOfTheBadCorpusIsRefusedWithItsMessage) {
  const auto files = bad_corpus();
  ASSERT_GE(files.size(), 15u);
  int accepted = 0, crashed = 0, wrong_message = 0, without_line = 0, not_at = 0;
  // Each problem (a line not indented, the closing count aside) starts with file:line:column.
  const std::regex located(R"(^[^ :]+:[0-9]+:[0-9]+: )");
  auto every_problem_located = [&](const std::string& output) {
    std::istringstream lines(output);
    std::string line;
    while (std::getline(lines, line)) {
      if (line.empty() || line[0] == ' ' || line.find(" problem(s); fix them") != std::string::npos) continue;
      if (!std::regex_search(line, located)) return false;
    }
    return true;
  };
  for (const auto& f : files) {
    SCOPED_TRACE(f.path);
    const auto r = run("validate " + f.path);
    if (r.status == 0) ++accepted;
    if (r.status != 0 && r.status != 2) ++crashed;  // a signal (-1) or an exit code nobody documented
    if (r.output.find(f.expected) == std::string::npos) ++wrong_message;
    if (!every_problem_located(r.output)) ++without_line;
    EXPECT_EQ(r.status, 2) << r.output;
    EXPECT_THAT(r.output, HasSubstr(f.expected));
    EXPECT_TRUE(printable(r.output)) << r.output;
    EXPECT_LT(r.output.size(), 8192u);
    // Where the problem is: its file and line, unless the file says none exists.
    ASSERT_FALSE(f.at.empty()) << "the file has no '# at: <file>:<line>' (or '# at: none (why)') line";
    if (f.at.rfind("none", 0) != 0) {
      const bool found = r.output.find("/" + f.at + ":") != std::string::npos;
      if (!found) ++not_at;
      EXPECT_TRUE(found) << "expected the problem at " << f.at << ":\n" << r.output;
    }
  }
  std::cout << "bad-file corpus: " << files.size() << " tried, " << accepted << " wrongly accepted, " << crashed
            << " crashed, " << wrong_message << " without the expected message, " << without_line
            << " with a problem without file:line:column, " << not_at << " not at their '# at:' line\n";
}

TEST_F(Cli, RunRefusesEveryFileOfTheBadCorpusBeforeOpeningAnything) {
  for (const auto& f : bad_corpus()) {
    SCOPED_TRACE(f.path);
    const auto db = (dir_ / "r.db").string();
    const auto r = run("run --quiet " + f.path + " --db " + db);
    EXPECT_EQ(r.status, 2) << r.output;
    EXPECT_THAT(r.output, HasSubstr(f.expected));
    EXPECT_FALSE(fs::exists(db)) << "the run opened its database before validating";
  }
}

TEST_F(Cli, ValidateChecksEveryRunAVaryMakesAgainstTheRelayBank) {
  const auto r = run("validate " + bad("vary-resistance-not-on-the-bank.toml"));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("run 'paper-nominal-rp7' (parasitic_resistance = 7 ohm at 200 s)"));
  EXPECT_THAT(r.output, HasSubstr("closest it makes is"));
  EXPECT_THAT(r.output, ::testing::Not(HasSubstr("paper-nominal-rp10'")));  // 10 ohm is on the bank
}

TEST_F(Cli, ValidateAcceptsAResistanceTheBankMakesFromTwoRelays) {
  // 10 ohm || 5 ohm = 3.333 ohm: the relay bank closes both, so the run can make it.
  const auto campaign = write("sweep.toml", "[campaign]\nname = \"sweep\"\nbase = \"" +
                                                source("experiments/paper-nominal.toml") +
                                                "\"\n[campaign.vary]\nparasitic_resistance = [{ value = 3.333, unit = "
                                                "\"ohm\" }]\nparasitic_at = { value = 200, unit = \"s\" }\n");
  const auto r = run("validate " + campaign);
  EXPECT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("3.333 ohm at 200 s"));
}

TEST_F(Cli, ValidateLoadsTheStandAsTheRunWill) {
  for (const std::string name : {"rig-names-a-missing-battery.toml", "cycler-uri-without-port.toml",
                                 "relay-uri-bad-baud.toml", "parasitic-not-on-the-hardware-bank.toml",
                                 "flight-plan-not-a-plan.toml"}) {
    SCOPED_TRACE(name);
    const auto r = run("validate " + bad(name));
    EXPECT_EQ(r.status, 2) << r.output;
  }
}

// The line of the first line of `file` (in tests/cli/data/bad) that holds `needle`.
int line_in(const std::string& file, const std::string& needle) {
  std::ifstream in(bad(file));
  std::string line;
  for (int n = 1; std::getline(in, line); ++n) {
    if (line.rfind("# ", 0) != 0 && line.find(needle) != std::string::npos) return n;  // not the '# expect:' line
  }
  return -1;
}

// A line of `output` holding both `where` and `what`.
bool reported_at(const std::string& output, const std::string& where, const std::string& what) {
  std::istringstream lines(output);
  std::string line;
  while (std::getline(lines, line)) {
    if (line.find(where) != std::string::npos && line.find(what) != std::string::npos) return true;
  }
  return false;
}

std::string at(const std::string& file, const std::string& needle) {
  return "/" + file + ":" + std::to_string(line_in(file, needle)) + ":";
}

TEST_F(Cli, ValidateReportsTheFilesProblemsAndTheStandsInOnePass) {
  const std::string f = "one-pass-file-and-stand.toml";
  const auto r = run("validate " + bad(f));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr(at(f, "seed = -1") + "8: 'seed' = -1 is out of range"));
  EXPECT_THAT(r.output, HasSubstr(at(f, "resistance = { value = 7") + "14: run 'bad': the parasitic load of 7 ohm"));
  EXPECT_THAT(r.output, HasSubstr("2 problem(s)"));
}

TEST_F(Cli, StandProblemsAreAtTheKeyThatNamesThem) {
  struct Case {
    std::string file, key, kind;
  };
  for (const Case& c : std::vector<Case>{
           {"cycler-uri-without-port.toml", "cycler = ", "run 'bad': [stand] cycler: device URI"},
           {"relay-uri-bad-baud.toml", "relays = ", "run 'bad': [stand] relays: device URI"},
           {"eload-uri-without-port.toml", "eload_uri = ", "run 'bad': [stand] eload_uri: device URI"},
           {"rig-names-a-missing-battery.toml", "rig = ", "run 'bad': rig file"},
           {"parasitic-not-on-the-hardware-bank.toml", "resistance = { value = 7", "cannot be made by the stand's relay bank"},
           {"parasitic-outside-the-eload-range.toml", "resistance = { value = 5000", "is outside the range of the electronic load"},
           {"waveform-too-many-rows.toml", "mode = \"waveform\"", "run 'bad': [profile] mode = \"waveform\""},
           {"limit-beyond-channel-range.toml", "max_discharge_current", "is beyond the 100 A current range of channel 1"},
           {"vary-resistance-not-on-the-bank.toml", "parasitic_resistance = [", "run 'paper-nominal-rp7'"}}) {
    SCOPED_TRACE(c.file);
    const auto r = run("validate " + bad(c.file));
    EXPECT_EQ(r.status, 2) << r.output;
    EXPECT_TRUE(reported_at(r.output, at(c.file, c.key), c.kind)) << at(c.file, c.key) << "\n" << r.output;
  }
}

TEST_F(Cli, ARigFileErrorIsAtTheRigKeyWithTheRigFilesOwnLineBeneath) {
  const auto r = run("validate " + bad("rig-channel-without-pack.toml"));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr(at("rig-channel-without-pack.toml", "rig = ") + "7: run 'bad': rig file"));
  EXPECT_THAT(r.output, HasSubstr("parts/rig-no-pack.toml:3:1: a channel needs at least one [[channel.pack]]"));
}

TEST_F(Cli, AFlightBeyondTheChannelsRangeIsRefusedAtItsPeakAndItsLimit) {
  // 116 A within the experiment's 130 A limit, on a simulated channel of 100 A:
  // the run would fail when the cycler stopped following; validate says so.
  const auto r = run("validate " + bad("flight-beyond-channel-range.toml"));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("parts/peak-116a.csv:54:2: run 'bad': current_a = 116 A (discharge) is beyond the "
                                  "100 A current range of channel 1 of rig"));
  EXPECT_THAT(r.output, HasSubstr(at("flight-beyond-channel-range.toml", "max_discharge_current") +
                                  "25: run 'bad': 'max_discharge_current' = 130 A is beyond the 100 A current range"));
}

TEST_F(Cli, VoltageLimitsThePacksAlreadyBreakAreValidationErrorsNamingTheLimitAndThePack) {
  const auto r = run("validate " + bad("pack-max-below-open-circuit.toml"));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr(at("pack-max-below-open-circuit.toml", "pack_max_voltage") +
                                  "20: 'pack_max_voltage' = 20 V is at or below the open-circuit voltage of pack 1 "
                                  "('"));
  EXPECT_THAT(r.output, HasSubstr("edge540-pack.toml') at the initial SOC 1 (20.91 V"));
  // And run refuses it the same way before opening anything, not at 0.1 s with a wiring message.
  const auto db = (dir_ / "r.db").string();
  const auto ran = run("run --quiet " + bad("pack-max-below-open-circuit.toml") + " --db " + db);
  EXPECT_EQ(ran.status, 2) << ran.output;
  EXPECT_THAT(ran.output, ::testing::Not(HasSubstr("sense wiring")));
  EXPECT_FALSE(fs::exists(db));
}

TEST_F(Cli, ProfileTimeStepIsCheckedOnEveryRowNotItsMedian) {
  const auto r = run("validate " + bad("profile-step-gap.toml"));
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_THAT(r.output, HasSubstr("step-gap.csv:4: gap of 999999999.900 s before this sample"));
}

TEST_F(Cli, FilesThatIncludeThemselvesAreAChainNotACrash) {
  const auto self = run("validate " + bad("battery-includes-itself.toml"));
  EXPECT_EQ(self.status, 2) << self.output;
  EXPECT_THAT(self.output, HasSubstr("self-cell.toml includes "));
  const auto pair = run("validate " + bad("battery-includes-each-other.toml"));
  EXPECT_EQ(pair.status, 2) << pair.output;
  EXPECT_THAT(pair.output, ::testing::ContainsRegex("cell-a.toml includes [^ ]*cell-b.toml includes [^ ]*cell-a.toml"));
  const auto campaign = run("validate " + bad("campaign-lists-itself.toml"));
  EXPECT_EQ(campaign.status, 2) << campaign.output;
  EXPECT_THAT(campaign.output,
              ::testing::ContainsRegex("campaign-lists-itself.toml includes [^ ]*campaign-lists-itself.toml"));
}

TEST_F(Cli, AFiveMegabyteFieldIsQuotedAsAShortExcerpt) {
  std::ifstream in(source("experiments/paper-nominal.toml"));
  std::stringstream text;
  text << in.rdbuf();
  std::string exp = text.str();
  const std::string from = "current = \"../profiles/currents/edge540-sample-b12.csv\"";
  ASSERT_NE(exp.find(from), std::string::npos);
  exp.replace(exp.find(from), from.size(), "current = \"" + std::string(5'000'000, 'x') + "\"");
  const auto r = run("validate " + write("huge.toml", exp));
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.output, HasSubstr("... (5000000 bytes)"));
  EXPECT_LT(r.output.size(), 4096u);
}

TEST_F(Cli, BinaryBytesInAFieldAreEscaped) {
  const auto r = run("validate " + bad("profile-binary-field.toml"));
  EXPECT_EQ(r.status, 2);
  EXPECT_THAT(r.output, HasSubstr("'\\x01\\x1b[31mred\\x7f' is not a number"));
  EXPECT_TRUE(printable(r.output)) << r.output;
}

TEST_F(Cli, CommandLineErrorsExitTwoAndHelpExitsZero) {
  for (const std::string& args : std::vector<std::string>{"", "frobnicate", "validate", "validate a.toml b.toml", "runs --no-such-option",
                                 "run --reconnect -1 " + source("experiments/paper-nominal.toml"),
                                 "run " + (dir_ / "missing.toml").string()}) {
    SCOPED_TRACE(args);
    const auto r = run(args);
    EXPECT_EQ(r.status, 2) << r.output;
    EXPECT_FALSE(r.output.empty());
  }
  const auto help = run("--help");
  EXPECT_EQ(help.status, 0);
  EXPECT_THAT(help.output, HasSubstr("validate"));
  const auto sub_help = run("validate --help");
  EXPECT_EQ(sub_help.status, 0);
  EXPECT_THAT(sub_help.output, HasSubstr("FILE"));
  EXPECT_EQ(run("--version").status, 0);
}

}  // namespace

namespace {

class MergeCli : public Cli {};

TEST_F(MergeCli, AMissingInputIsRefusedBeforeAnythingIsWritten) {
  const auto r = run("merge '" + (dir_ / "nowhere.db").string() + "' -o '" + (dir_ / "lab.db").string() + "'");
  EXPECT_EQ(r.status, 2) << r.output;
  EXPECT_THAT(r.output, ::testing::HasSubstr("nowhere.db"));
  EXPECT_THAT(r.output, ::testing::HasSubstr("no such results database"));
  EXPECT_FALSE(fs::exists(dir_ / "lab.db"));
}

TEST_F(MergeCli, TheOutputNamedAsAnInputIsRefusedEvenThroughAnotherName) {
  const std::string db = write("lab.db", "");
  fs::create_symlink(db, dir_ / "alias.db");
  for (const std::string& out : {db, (dir_ / "alias.db").string()}) {
    const auto r = run("merge '" + db + "' -o '" + out + "'");
    EXPECT_EQ(r.status, 2) << r.output;
    EXPECT_THAT(r.output, ::testing::HasSubstr("is the output too"));
  }
  EXPECT_EQ(fs::file_size(db), 0u);
}

TEST_F(MergeCli, NoInputOrNoOutputIsAUsageError) {
  EXPECT_EQ(run("merge -o '" + (dir_ / "lab.db").string() + "'").status, 2);
  EXPECT_EQ(run("merge '" + write("a.db", "") + "'").status, 2);
}

}  // namespace
