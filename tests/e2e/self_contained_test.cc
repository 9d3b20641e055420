// A database is all a run needs (schema version 7): `hilstand report`,
// `metrics`, `reprocess` and `show` read the files a run used from the copies
// stored with it, so the database moved alone into an empty directory (the
// experiment, profile, flight plan, aircraft and battery files gone) gives the
// same outputs, byte for byte. A run from before version 7 (no stored inputs)
// falls back to its paths and says so clearly when they are not there.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <fmt/format.h>

#include "../report/real_campaign.h"
#include "e2e_fixture.h"
#include "store/sqlite.h"

namespace hilstand::e2e {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;
using hilstand::testing::run_command;

std::string read_all(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// Every row of the analysis named `name` of run 1, except its wall-clock header.
std::string analysis_rows(const fs::path& db_path, const std::string& name) {
  store::Database db(db_path.string(), store::OpenMode::kReadOnly);
  std::string out;
  for (const char* table : {"estimates", "predictions", "parasitic_estimates", "events"}) {
    store::Statement s(db,
                       fmt::format("SELECT t.* FROM {} t JOIN analyses a ON a.id = t.analysis_id "
                                   "WHERE a.run_id = 1 AND a.name = ? ORDER BY t.rowid",
                                   table),
                       "dumping");
    s.bind(1, name);
    while (s.step()) {
      for (int i = 0; i < s.column_count(); ++i) {
        if (s.column_name(i) != "analysis_id") out += store::format_value(s.column_value(i)) + ",";
      }
      out += "\n";
    }
  }
  return out;
}

struct Outputs {
  std::string report_html, metrics, reprocess, show, analysis;
  int report_rc = -1, metrics_rc = -1, reprocess_rc = -1, show_rc = -1;
};

// report, metrics, reprocess and show of run 1 in `dir` (the database as results.db there), from `dir`.
Outputs outputs_in(const fs::path& dir) {
  Outputs o;
  const std::string cd = fmt::format("cd '{}' && '{}'", dir.string(), binary("hilstand"));
  std::string log;
  o.report_rc = run_command(fmt::format("{} report 1 --db results.db -o report.html", cd), &log);
  EXPECT_EQ(o.report_rc, 0) << log;
  EXPECT_THAT(log, Not(HasSubstr("could not be read"))) << log;
  o.report_html = read_all(dir / "report.html");
  o.metrics_rc = run_command(fmt::format("{} metrics 1 --db results.db --format json", cd), &o.metrics);
  o.reprocess_rc = run_command(fmt::format("{} reprocess 1 --db results.db --name again", cd), &o.reprocess);
  o.show_rc = run_command(fmt::format("{} show 1 --db results.db", cd), &o.show);
  o.analysis = analysis_rows(dir / "results.db", "again");
  return o;
}

// A short run of the sample flight made with relative paths from `dir`: the
// profile, the flight plan and its aircraft, the battery file beside the experiment.
void make_run(const fs::path& dir) {
  fs::create_directories(dir / "plans");
  fs::create_directories(dir / "aircraft");
  fs::create_directories(dir / "batteries");
  fs::copy_file(source("profiles/flightplans/edge540-sample.toml"), dir / "plans/edge540-sample.toml");
  fs::copy_file(source("profiles/aircraft/edge540t.toml"), dir / "aircraft/edge540t.toml");
  fs::copy_file(source("profiles/batteries/edge540-pack.toml"), dir / "batteries/pack.toml");
  {
    std::ifstream in(source("profiles/currents/edge540-sample-b12.csv"));
    std::ofstream out(dir / "profile.csv");
    std::string line;
    std::getline(in, line);
    out << line << '\n';
    while (std::getline(in, line)) {
      if (std::stod(line.substr(0, line.find(','))) > 90 + 1e-9) break;
      out << line << '\n';
    }
  }
  // The rig (the simulator's, which names battery files of its own) stays where it is.
  std::ofstream(dir / "short.toml") << "[stand]\nrig = \"" << source("profiles/rigs/edge540-stand.toml") << "\"\n"
                                    << R"(channel = 1
[experiment]
name = "short-run"
description = "a short run whose files are all given by relative paths"
seed = 3
[battery]
initial_soc = 1.0
[[battery.pack]]
file = "batteries/pack.toml"
[[battery.pack]]
file = "batteries/pack.toml"
R_s = { value = 0.021, unit = "ohm" }
[profile]
current = "profile.csv"
[flight_plan]
file = "plans/edge540-sample.toml"
[[parasitic]]
at = { value = 30, unit = "s" }
resistance = { value = 5, unit = "ohm" }
[safety]
pack_min_voltage = { value = 17, unit = "V" }
pack_max_voltage = { value = 21.25, unit = "V" }
max_discharge_current = { value = 100, unit = "A" }
max_charge_current = { value = 0, unit = "A" }
watchdog = { value = 2, unit = "s" }
[prognoser]
prediction_interval = { value = 30, unit = "s" }
load_bound_fraction = 0.3
detection_threshold = { value = 0.5, unit = "A" }
)";
  std::string log;
  ASSERT_EQ(run_command(fmt::format("cd '{}' && '{}' run short.toml --db results.db --quiet", dir.string(),
                                    binary("hilstand")),
                        &log),
            0)
      << log;
}

TEST(SelfContained, TheDatabaseMovedAloneIntoAnEmptyDirectoryGivesTheSameReportMetricsReprocessAndShow) {
  TempDir tmp;
  const fs::path made = fs::path(tmp.file("bench"));
  make_run(made);
  if (::testing::Test::HasFatalFailure()) return;
  const fs::path stash = fs::path(tmp.file("stash.db"));
  fs::copy_file(made / "results.db", stash);

  const Outputs here = outputs_in(made);
  EXPECT_EQ(here.metrics_rc, 0) << here.metrics;
  EXPECT_EQ(here.reprocess_rc, 0) << here.reprocess;
  EXPECT_EQ(here.show_rc, 0) << here.show;
  EXPECT_THAT(here.report_html, HasSubstr("plans/edge540-sample.toml"));  // the plan, as the run named it
  EXPECT_FALSE(here.analysis.empty());

  // Another machine: nothing of the bench left, the database alone in an empty directory.
  fs::remove_all(made);
  const fs::path elsewhere = fs::path(tmp.file("elsewhere"));
  fs::create_directories(elsewhere);
  fs::rename(stash, elsewhere / "results.db");
  const Outputs there = outputs_in(elsewhere);
  EXPECT_EQ(there.reprocess_rc, 0) << there.reprocess;
  EXPECT_TRUE(there.report_html == here.report_html);  // (not printed: megabytes)
  EXPECT_EQ(there.metrics, here.metrics);
  EXPECT_EQ(there.reprocess, here.reprocess);
  EXPECT_EQ(there.analysis, here.analysis);
  // The re-analyses were made at different wall-clock times: only that differs.
  const std::regex utc("\\d{4}-\\d\\d-\\d\\dT\\d\\d:\\d\\d:\\d\\d\\.\\d{3}Z");
  EXPECT_EQ(std::regex_replace(there.show, utc, "<utc>"), std::regex_replace(here.show, utc, "<utc>"));

  // show names the run and every file it read, with its SHA-256.
  EXPECT_THAT(there.show, ::testing::ContainsRegex("uuid +[0-9a-f]{8}-[0-9a-f]{4}-4[0-9a-f]{3}-[89ab][0-9a-f]{3}-"
                                                   "[0-9a-f]{12}"));
  EXPECT_THAT(there.show, ::testing::ContainsRegex("channel +1"));
  // The cycler's serial, as it identified itself when the stand was prepared (the simulator's system id).
  EXPECT_THAT(there.show, ::testing::ContainsRegex("cycler serial +HILSTAND-SIM-EDGE540"));

  // Merged into a lab's database (twice: the second adds nothing), the run reports the same there too.
  const fs::path lab = fs::path(tmp.file("lab"));
  fs::create_directories(lab);
  std::string log;
  for (const char* added : {"1 run(s) added, 0 already", "0 run(s) added, 1 already"}) {
    ASSERT_EQ(run_command(fmt::format("cd '{}' && '{}' merge '{}' -o results.db", lab.string(), binary("hilstand"),
                                      (elsewhere / "results.db").string()),
                          &log),
              0)
        << log;
    EXPECT_THAT(log, HasSubstr(added));
  }
  // (Both now have the re-analysis: the report says how many analyses a run has.)
  for (const fs::path& d : {elsewhere, lab}) {
    ASSERT_EQ(run_command(fmt::format("cd '{}' && '{}' report 1 --db results.db -o after.html", d.string(),
                                      binary("hilstand")),
                          &log),
              0)
        << log;
  }
  EXPECT_TRUE(read_all(lab / "after.html") == read_all(elsewhere / "after.html"));
  for (const char* line : {"experiment +[0-9a-f]{64} +[0-9]+ +short.toml", "profile +[0-9a-f]{64} +14090 +profile.csv",
                           "flight_plan +[0-9a-f]{64} +[0-9]+ +plans/edge540-sample.toml",
                           "aircraft +[0-9a-f]{64} +[0-9]+ +plans/../aircraft/edge540t.toml",
                           "battery +[0-9a-f]{64} +[0-9]+ +batteries/pack.toml",
                           "rig +[0-9a-f]{64} +[0-9]+ +/.*/profiles/rigs/edge540-stand.toml"}) {
    EXPECT_THAT(there.show, ::testing::ContainsRegex(line)) << there.show;
  }
}

TEST(SelfContained, ARunFromBeforeVersion7WhoseFilesAreGoneIsAClearErrorNotALostPrediction) {
  TempDir tmp;
  const fs::path made = fs::path(tmp.file("bench"));
  make_run(made);
  if (::testing::Test::HasFatalFailure()) return;
  const fs::path elsewhere = fs::path(tmp.file("elsewhere"));
  fs::create_directories(elsewhere);
  fs::copy_file(made / "results.db", elsewhere / "results.db");
  {
    // As a run migrated from version 6 reads: no stored inputs.
    store::Database db((elsewhere / "results.db").string(), store::OpenMode::kReadWrite);
    db.exec("DELETE FROM run_inputs; DELETE FROM input_files;", "forgetting the inputs");
  }
  const std::string cd = fmt::format("cd '{}' && '{}'", elsewhere.string(), binary("hilstand"));
  std::string log;
  EXPECT_EQ(run_command(fmt::format("{} report 1 --db results.db -o report.html", cd), &log), 0) << log;
  EXPECT_THAT(log, HasSubstr("before schema version 7")) << log;
  EXPECT_THAT(log, HasSubstr("plans/edge540-sample.toml")) << log;
  EXPECT_NE(run_command(fmt::format("{} reprocess 1 --db results.db --name again", cd), &log), 0) << log;
  EXPECT_THAT(log, HasSubstr("before schema version 7")) << log;
  EXPECT_THAT(log, HasSubstr("batteries/pack.toml")) << log;
  // From the directory the run was made in, the old paths still work.
  EXPECT_EQ(run_command(fmt::format("cd '{}' && '{}' reprocess 1 --db '{}' --name again", made.string(),
                                    binary("hilstand"), (elsewhere / "results.db").string()),
                        &log),
            0)
      << log;
}

}  // namespace
}  // namespace hilstand::e2e
