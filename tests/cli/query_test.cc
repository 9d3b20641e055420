// `hilstand query` as a user meets it: the real build/bin/hilstand on a
// database written by a real `hilstand run` of a short simulated experiment.
// It leaves the directory as it found it, refuses pragmas, streams its rows
// (peak memory does not grow with the row count) and stops at --timeout.

#include <fcntl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "data/recording.h"
#include "support/shell_command.h"

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <set>
#include <string>
#include <vector>

namespace {

using ::testing::HasSubstr;
namespace fs = std::filesystem;

std::string source(const std::string& rel) { return std::string(HILSTAND_SOURCE_DIR) + "/" + rel; }
std::string hilstand() { return std::string(HILSTAND_BINARY_DIR) + "/bin/hilstand"; }

using Result = hilstand::testing::CommandResult;

// `timeout` bounds every command: a hung query fails the test instead of hanging it.
Result run(const std::string& args) { return hilstand::testing::run_shell("timeout -s KILL 300 " + hilstand() + " " + args); }

std::string quoted(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

std::set<std::string> listing(const fs::path& dir) {
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.insert(e.path().filename().string());
  return names;
}

std::string bytes_of(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

struct Measured {
  int status = -1;
  long peak_rss_kib = 0;
  std::size_t lines = 0;
};

// Runs `hilstand args...` with stdout into `out_path` and measures its peak resident set.
Measured measure(const std::vector<std::string>& args, const std::string& out_path) {
  std::vector<std::string> argv = {hilstand()};
  argv.insert(argv.end(), args.begin(), args.end());
  std::vector<char*> c;
  for (auto& a : argv) c.push_back(a.data());
  c.push_back(nullptr);
  std::vector<std::string> env;
  for (char** e = environ; *e; ++e) env.emplace_back(*e);
#ifdef __SANITIZE_ADDRESS__
  // ASan keeps freed blocks in a quarantine (256 MB by default) before reusing
  // them, so a streaming loop's peak would be the quarantine's: measure
  // without it.
  const std::string no_quarantine = "quarantine_size_mb=0:thread_local_quarantine_size_kb=0";
  bool found = false;
  for (auto& e : env) {
    if (e.rfind("ASAN_OPTIONS=", 0) == 0) {
      e += ":" + no_quarantine;
      found = true;
    }
  }
  if (!found) env.push_back("ASAN_OPTIONS=" + no_quarantine);
#endif
  std::vector<char*> envp;
  for (auto& e : env) envp.push_back(e.data());
  envp.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    const int fd = ::open(out_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) ::dup2(fd, STDOUT_FILENO);
    ::alarm(300);  // bounded: killed if it never ends
    ::execve(c[0], c.data(), envp.data());
    ::_exit(127);
  }
  Measured m;
  int w = 0;
  rusage usage{};
  if (::wait4(pid, &w, 0, &usage) != pid) return m;
  m.status = WIFEXITED(w) ? WEXITSTATUS(w) : -1;
  m.peak_rss_kib = usage.ru_maxrss;
  std::ifstream in(out_path);
  std::string line;
  while (std::getline(in, line)) ++m.lines;
  return m;
}

class Query : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("hilstand-query-" + std::to_string(::getpid()) + "-" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_ / "db");
    db_ = (dir_ / "db" / "results.db").string();
  }
  void TearDown() override { fs::remove_all(dir_); }

  // An experiment on the simulated rig `rig` with two nominal packs; `load` is
  // its [profile] or [procedure] and its [flight_plan], as the test needs.
  std::string experiment(const std::string& name, int seed, const std::string& rig, const std::string& load,
                         double max_discharge_a = 100, double prediction_interval_s = 30) const {
    const std::string pack = source("profiles/batteries/edge540-pack.toml");
    return fmt::format(
        "[experiment]\nname = \"{}\"\nseed = {}\n[stand]\nrig = \"{}\"\nchannel = 1\n[battery]\ninitial_soc = 1.0\n"
        "[[battery.pack]]\nfile = \"{}\"\n[[battery.pack]]\nfile = \"{}\"\n{}"
        "[safety]\npack_min_voltage = {{ value = 17, unit = \"V\" }}\npack_max_voltage = {{ value = 21.25, unit = \"V\" }}\n"
        "max_discharge_current = {{ value = {}, unit = \"A\" }}\nmax_charge_current = {{ value = 0, unit = \"A\" }}\n"
        "watchdog = {{ value = 2, unit = \"s\" }}\n"
        "[prognoser]\nprediction_interval = {{ value = {}, unit = \"s\" }}\nload_bound_fraction = 0.3\n"
        "detection_threshold = {{ value = 0.5, unit = \"A\" }}\n",
        name, seed, source(rig), pack, pack, load, max_discharge_a, prediction_interval_s);
  }

  // A real database: `hilstand run` of 3 s at 10 A on the simulated rig.
  void record_a_run() {
    std::string profile = "time_s,current_a\n";
    for (int k = 0; k <= 30; ++k) profile += std::to_string(k * 0.1) + "," + (k == 0 ? "0" : "10") + "\n";
    std::ofstream(dir_ / "p.csv") << profile;
    std::ofstream(dir_ / "e.toml") << experiment(
        "short", 3, "profiles/rigs/edge540-stand.toml",
        fmt::format("[profile]\ncurrent = \"{}\"\n[flight_plan]\nfile = \"{}\"\n", (dir_ / "p.csv").string(),
                    source("profiles/flightplans/edge540-sample.toml")));
    const auto r = run("run --quiet " + (dir_ / "e.toml").string() + " --db " + db_);
    ASSERT_EQ(r.status, 0) << r.output;
  }

  fs::path dir_;
  std::string db_;
};

// The samples of a real run as Battery Data Format files, one per pack, read
// back by hilstand's own reader: each pack's voltage and the battery current
// (charge positive in the file) at every sample, and never over a file.
TEST_F(Query, ExportWritesBatteryDataFormatFilesThatReadBack) {
  record_a_run();
  const std::string out = (dir_ / "bdf").string();
  const auto r = run("export 1 --format bdf --out-dir " + out + " --db " + db_);
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("run1-pack2.bdf.csv"));
  const std::string csv = (dir_ / "samples.csv").string();
  ASSERT_EQ(run("export 1 --format csv --db " + db_ + " > " + csv).status, 0);
  const auto own = hilstand::data::read_recording(csv);
  ASSERT_EQ(own.pack_voltage_v.size(), 2u);
  ASSERT_GT(own.size(), 20u);
  for (int pack = 1; pack <= 2; ++pack) {
    const auto bdf = hilstand::data::read_recording(out + "/run1-pack" + std::to_string(pack) + ".bdf.csv");
    EXPECT_EQ(bdf.format, "Battery Data Format");
    ASSERT_EQ(bdf.size(), own.size());
    for (std::size_t k = 0; k < bdf.size(); ++k) {
      EXPECT_NEAR(bdf.time_s[k], own.time_s[k], 1e-9) << k;
      EXPECT_NEAR(bdf.voltage_v[k], own.pack_voltage_v[pack - 1][k], 1e-8) << k;
      EXPECT_NEAR(bdf.current_a[k], own.current_a[k], 1e-8) << k;
    }
    // The 10 A discharge, positive again once read; the run ends with one sample after the output went off.
    EXPECT_GT(bdf.current_a[bdf.size() - 2], 5.0);
    EXPECT_LT(std::abs(bdf.current_a.back()), 0.5);
  }
  std::ifstream first(out + "/run1-pack1.bdf.csv");
  std::string header;
  std::getline(first, header);
  EXPECT_EQ(header, "test_time_second,voltage_volt,current_ampere,unix_time_second");
  const auto again = run("export 1 --format bdf --out-dir " + out + " --db " + db_);
  EXPECT_EQ(again.status, 2);
  EXPECT_THAT(again.output, HasSubstr("does not write over it"));
  EXPECT_EQ(run("export 1 --format bdf --db " + db_).status, 2);  // no --out-dir
}

TEST_F(Query, LeavesTheDirectoryOfAClosedDatabaseAsItFoundIt) {
  record_a_run();
  const auto before = listing(dir_ / "db");
  ASSERT_EQ(before, std::set<std::string>{"results.db"});
  const std::string content = bytes_of(db_);
  for (const char* format : {"table", "csv", "json"}) {
    const auto r =
        run("query --db " + db_ + " --format " + format + " \"SELECT experiment_name, outcome FROM run_summary\"");
    EXPECT_EQ(r.status, 0) << r.output;
    EXPECT_THAT(r.output, HasSubstr("short"));
    EXPECT_EQ(listing(dir_ / "db"), before) << format;
  }
  for (const char* command : {"runs", "show 1"}) {
    const auto r = run(std::string(command) + " --db " + db_);
    EXPECT_EQ(r.status, 0) << r.output;
    EXPECT_EQ(listing(dir_ / "db"), before) << command;
  }
  EXPECT_EQ(bytes_of(db_), content);
}

// One spelling of a run in every command that takes one: RUN, or --run RUN as
// `fit` has it; both at once, or neither, is a usage error (exit 2).
TEST_F(Query, EveryCommandTakesARunAsRunOrDashDashRun) {
  record_a_run();
  for (const std::string command : {"show", "export", "report"}) {
    SCOPED_TRACE(command);
    const std::string out = command == "report" ? " -o " + (dir_ / "report.html").string() : "";
    const auto positional = run(command + " 1 --db " + db_ + out);
    const auto named = run(command + " --run 1 --db " + db_ + out);
    EXPECT_EQ(positional.status, 0) << positional.output;
    EXPECT_EQ(named.status, 0) << named.output;
    if (command == "report") continue;  // several runs: RUN... and --run together are one list
    EXPECT_EQ(named.output, positional.output);
    EXPECT_EQ(run(command + " 1 --run 1 --db " + db_).status, 2);
    const auto neither = run(command + " --db " + db_);
    EXPECT_EQ(neither.status, 2) << neither.output;
    EXPECT_THAT(neither.output, HasSubstr("[RUN,--run]"));
  }
}

// `runs` says whose runs they are, and lists one host's, one stand's or those since a time.
TEST_F(Query, RunsShowsWhoseRunsAndFiltersByHostStandAndStart) {
  record_a_run();
  char host[256] = {};
  ASSERT_EQ(::gethostname(host, sizeof host - 1), 0);
  const auto all = run("runs --db " + db_);
  ASSERT_EQ(all.status, 0) << all.output;
  EXPECT_THAT(all.output, HasSubstr("stand_host"));
  EXPECT_THAT(all.output, HasSubstr(host));
  const auto mine =
      run("runs --db " + db_ + " --format json --host " + quoted(host) + " --stand HILSTAND-SIM-EDGE540");
  EXPECT_EQ(mine.status, 0) << mine.output;
  EXPECT_THAT(mine.output, HasSubstr("\"short\""));
  const auto other = run("runs --db " + db_ + " --host not-" + quoted(host));
  EXPECT_EQ(other.status, 0) << other.output;
  EXPECT_THAT(other.output, HasSubstr("match --host, --stand and --since as given"));
  EXPECT_THAT(run("runs --db " + db_ + " --since 2999-01-01").output, HasSubstr("match --host"));
  const auto bad = run("runs --db " + db_ + " --since yesterday");
  EXPECT_EQ(bad.status, 2) << bad.output;
  EXPECT_THAT(bad.output, HasSubstr("give a date (2026-12-01) or a UTC time"));
}

TEST_F(Query, RefusesPragmasWhateverTheirCase) {
  record_a_run();
  for (const char* sql : {"PRAGMA query_only = 0", "pRaGmA user_version", "/* x */ PRAGMA journal_mode=DELETE",
                          "SELECT * FROM Pragma_Journal_Mode"}) {
    SCOPED_TRACE(sql);
    const auto r = run("query --db " + db_ + " " + quoted(sql));
    EXPECT_EQ(r.status, 2) << r.output;
    EXPECT_THAT(r.output, ::testing::AnyOf(HasSubstr("pragmas are refused"), HasSubstr("not authorized")));
  }
  const auto ok = run("query --db " + db_ + " --format csv \"SELECT name FROM pragma_table_info('runs') LIMIT 1\"");
  EXPECT_EQ(ok.status, 0) << ok.output;
  EXPECT_EQ(ok.output, "name\nid\n");
}

TEST_F(Query, TimeoutStopsALongQueryWithAClearErrorAndStatus) {
  record_a_run();
  const auto r = run("query --db " + db_ + " --timeout 1 " +
                     quoted("WITH RECURSIVE c(x) AS (SELECT 1 UNION ALL SELECT x + 1 FROM c) SELECT COUNT(*) FROM c"));
  EXPECT_EQ(r.status, 1) << r.output;
  EXPECT_THAT(r.output, HasSubstr("ran longer than --timeout 1 s and was stopped"));
  const auto quick = run("query --db " + db_ + " --timeout 30 --format csv \"SELECT COUNT(*) AS n FROM runs\"");
  EXPECT_EQ(quick.status, 0) << quick.output;
  EXPECT_EQ(quick.output, "n\n1\n");
}

// Rows are printed as they are stepped: a hundred times the rows, about the
// same peak memory (held in memory, 10^6 rows of three values take well over
// 100 MB). Only a generous bound is asserted; the figures are printed.
TEST_F(Query, PeakMemoryDoesNotGrowWithTheNumberOfRows) {
  record_a_run();
  auto rows = [&](long n) {
    return "WITH RECURSIVE c(x) AS (SELECT 1 UNION ALL SELECT x + 1 FROM c LIMIT " + std::to_string(n) +
           ") SELECT x, x * 0.5 AS half, 'row ' || x AS label FROM c";
  };
  const Measured small = measure({"query", "--db", db_, "--format", "csv", rows(10'000)}, (dir_ / "small.csv").string());
  const Measured large =
      measure({"query", "--db", db_, "--format", "csv", rows(1'000'000)}, (dir_ / "large.csv").string());
  ASSERT_EQ(small.status, 0);
  ASSERT_EQ(large.status, 0);
  EXPECT_EQ(small.lines, 10'001u);
  EXPECT_EQ(large.lines, 1'000'001u);
  std::cout << "hilstand query peak RSS: 10^4 rows " << small.peak_rss_kib << " KiB, 10^6 rows "
            << large.peak_rss_kib << " KiB\n";
  EXPECT_LT(large.peak_rss_kib, small.peak_rss_kib + 32 * 1024);
  const Measured json =
      measure({"query", "--db", db_, "--format", "json", rows(1'000'000)}, (dir_ / "large.json").string());
  ASSERT_EQ(json.status, 0);
  std::cout << "hilstand query --format json peak RSS, 10^6 rows: " << json.peak_rss_kib << " KiB\n";
  EXPECT_LT(json.peak_rss_kib, small.peak_rss_kib + 32 * 1024);
}

// A procedure run end to end on the simulated rig: `hilstand run` plays the
// steps, `show` and `export --table steps` say when each began and ended and
// why, and a re-analysis of a run with no flight plan estimates without predicting.
TEST_F(Query, AProcedureRunStoresItsStepsAndReprocessesWithoutAPlan) {
  std::ofstream(dir_ / "p.toml") << experiment(
      "steps", 4, "profiles/rigs/lab-stand.toml",
      "[procedure]\n"
      "[[procedure.step]]\nname = \"settle\"\nkind = \"rest\"\nduration = { value = 2, unit = \"s\" }\n"
      "[[procedure.step]]\nname = \"draw\"\nkind = \"current\"\ncurrent = { value = 20, unit = \"A\" }\n"
      "until_charge = { value = 60, unit = \"C\" }\nduration = { value = 60, unit = \"s\" }\n"
      "[[procedure.step]]\nname = \"blips\"\nkind = \"pulses\"\nhigh = { value = 10, unit = \"A\" }\n"
      "high_duration = { value = 1, unit = \"s\" }\nlow_duration = { value = 1, unit = \"s\" }\ncount = 3\n",
      40);
  const auto r = run("run --quiet " + (dir_ / "p.toml").string() + " --db " + db_);
  ASSERT_EQ(r.status, 0) << r.output;
  EXPECT_THAT(r.output, HasSubstr("procedure done: 3 step(s) in 11.0 s"));
  const auto show = run("show 1 --db " + db_);
  ASSERT_EQ(show.status, 0) << show.output;
  EXPECT_THAT(show.output, HasSubstr("procedure steps"));
  EXPECT_THAT(show.output, HasSubstr("draw    current          2        5  charge 0.0166667 Ah"));
  const auto events = run("export 1 --table events --db " + db_);
  EXPECT_THAT(events.output, HasSubstr("2,step,step 2 'draw' (current) until duration 60 s or charge 0.0166667 Ah"));
  const auto steps = run("export 1 --table steps --db " + db_);
  ASSERT_EQ(steps.status, 0) << steps.output;
  // 20 A until 60 C: 3 s (the cycler's noise does not move it by a tick).
  EXPECT_THAT(steps.output, HasSubstr("step,name,kind,started_s,ended_s,end_reason,charge_ah"));
  EXPECT_THAT(steps.output, HasSubstr("1,settle,rest,0,2,duration 2 s,"));
  EXPECT_THAT(steps.output, HasSubstr("2,draw,current,2,5,charge 0.0166667 Ah,"));
  EXPECT_THAT(steps.output, HasSubstr("3,blips,pulses,5,11,3 pulses done,"));
  const auto samples = run("query --format csv \"SELECT COUNT(*) AS n, MAX(set_current_a) AS peak FROM samples\" --db " + db_);
  EXPECT_THAT(samples.output, HasSubstr("111,20"));  // 110 during the procedure, one after its stop
  const auto predictions = run("query --format csv \"SELECT COUNT(*) AS n FROM predictions\" --db " + db_);
  EXPECT_THAT(predictions.output, HasSubstr("\n0"));
  const auto re = run("reprocess 1 --name again --db " + db_);
  ASSERT_EQ(re.status, 0) << re.output;
  const auto estimates = run("query --format csv \"SELECT COUNT(*) FROM estimates e JOIN analyses a ON a.id = e.analysis_id "
                             "WHERE a.name = 'again'\" --db " + db_);
  EXPECT_THAT(estimates.output, HasSubstr("\n222"));  // two packs, every sample
}

// A flight log as the prognoser's demand, end to end: the replayed current is
// also what the live prognoser predicts against, and the report draws it.
TEST_F(Query, ARecordedDemandIsPredictedAgainstLiveAndDrawnInTheReport) {
  std::string profile = "time_s,current_a\n";
  for (int k = 0; k <= 600; ++k) profile += std::to_string(k * 0.1) + "," + (k < 300 ? "20" : "10") + "\n";
  std::ofstream(dir_ / "log.csv") << profile;
  std::ofstream(dir_ / "e.toml") << experiment("log", 3, "profiles/rigs/edge540-stand.toml",
                                               "[profile]\ncurrent = \"log.csv\"\n[flight_plan]\nrecorded = \"log.csv\"\n",
                                               100, 10);
  const auto validate = run("validate " + (dir_ / "e.toml").string());
  ASSERT_EQ(validate.status, 0) << validate.output;
  EXPECT_THAT(validate.output, ::testing::Not(HasSubstr("warning")));
  const auto r = run("run --quiet " + (dir_ / "e.toml").string() + " --db " + db_);
  ASSERT_EQ(r.status, 0) << r.output;
  // Predictions every 10 s over the 60 s log, as against a plan of that length.
  const auto n = run("query --format csv \"SELECT COUNT(DISTINCT time_s) FROM predictions\" --db " + db_);
  EXPECT_THAT(n.output, HasSubstr("\n7"));
  const std::string html = (dir_ / "r.html").string();
  const auto rep = run("report 1 --db " + db_ + " -o " + html);
  ASSERT_EQ(rep.status, 0) << rep.output;
  std::ifstream in(html);
  const std::string page((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  EXPECT_THAT(page, HasSubstr("recorded demand " + (dir_ / "log.csv").string()));
  EXPECT_THAT(rep.output, ::testing::Not(HasSubstr("could not be read")));
}

}  // namespace
