// The command line as a user meets it: build/bin/hilstand run as a process,
// its exit status and what it prints, on files written into a temp dir.

#include <sys/wait.h>
#include <unistd.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

struct Result {
  int status = -1;
  std::string output;  // stdout and stderr together
};

Result run(const std::string& args) {
  const std::string cmd = std::string(HILSTAND_BINARY_DIR) + "/bin/hilstand " + args + " 2>&1";
  Result r;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buffer{};
  while (const auto n = fread(buffer.data(), 1, buffer.size(), p)) r.output.append(buffer.data(), n);
  const int w = pclose(p);
  r.status = WIFEXITED(w) ? WEXITSTATUS(w) : -1;
  return r;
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
  EXPECT_THAT(r.output, HasSubstr("bad.csv:3: column 'current_a': 'x' is not a number"));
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

}  // namespace
