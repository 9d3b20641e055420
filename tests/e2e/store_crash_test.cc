// A kill while the database file is being created: real `hilstand run`
// processes of a short simulated experiment into a new database, SIGKILLed at
// many moments around the creation. Whatever the moment, there is no file
// at the database's name or a complete one that readers (the library and
// `hilstand runs`) accept; what a killed creation left under its temporary
// name is never read and is removed by the next writer.

#include <gtest/gtest.h>

#include <algorithm>
#include <iostream>

#include "e2e_fixture.h"
#include "store/results_store.h"

namespace hilstand::e2e {
namespace {

int run_command(const std::string& command) {
  const int w = std::system(command.c_str());
  return WIFEXITED(w) ? WEXITSTATUS(w) : -1;
}

bool has_entries(const fs::path& dir) {
  std::error_code ec;
  return fs::directory_iterator(dir, ec) != fs::directory_iterator();
}

TEST(StoreCrash, AKillDuringCreationLeavesNoFileOrAFileReadersAccept) {
  TempDir dir;
  ExperimentSpec spec;
  spec.name = "crash";
  spec.stand = "rig = \"" + source("profiles/rigs/edge540-stand.toml") + "\"\nchannel = 1\n";
  spec.profile_path = constant_profile(dir, 2.0, 10.0);
  spec.watchdog_s = 2.0;
  const std::string experiment = dir.write("experiment.toml", experiment_toml(spec));

  // How long a creation takes here, from the first name in the directory to
  // the database at its own name: the kills are spread over that and beyond.
  int calibrations = 0;
  auto creation_time = [&] {
    const fs::path db_dir = dir.file("calibration" + std::to_string(calibrations++));
    fs::create_directories(db_dir);
    Child run({binary("hilstand"), "run", "--quiet", experiment, "--db", (db_dir / "results.db").string()},
              dir.file("run.log"));
    const auto deadline = Clock::now() + 20s;
    while (!has_entries(db_dir) && Clock::now() < deadline) std::this_thread::sleep_for(50us);
    const auto first = Clock::now();
    while (!fs::exists(db_dir / "results.db") && Clock::now() < deadline) std::this_thread::sleep_for(50us);
    const auto took = Clock::now() - first;
    run.signal(SIGKILL);
    run.wait(10s);
    return std::chrono::duration_cast<std::chrono::microseconds>(took);
  };
  // The slowest of three: fsync times vary a lot on a shared machine.
  const std::chrono::microseconds creation = std::max({creation_time(), creation_time(), creation_time()});
  std::cout << "a creation took " << creation.count() << " us here\n";

  constexpr int kKills = 48;
  int killed = 0, no_file = 0, complete = 0, refused_by_reader = 0, refused_by_runs = 0, temp_left = 0;
  for (int i = 0; i < kKills; ++i) {
    const fs::path db_dir = dir.file("db" + std::to_string(i));
    fs::create_directories(db_dir);
    const std::string db = (db_dir / "results.db").string();
    Child run({binary("hilstand"), "run", "--quiet", experiment, "--db", db}, dir.file("run.log"));
    // The creation starts when the first name appears in the directory; kill
    // from then on, over twice the creation's time (a few kills before it, too).
    const auto deadline = Clock::now() + 20s;
    if (i >= 4) {
      while (!has_entries(db_dir) && run.running() && Clock::now() < deadline) std::this_thread::sleep_for(50us);
      std::this_thread::sleep_for(creation * 2 * (i - 4) / (kKills - 5));
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(5 * i));
    }
    run.signal(SIGKILL);
    if (run.wait(10s) == -SIGKILL) ++killed;

    for (const auto& e : fs::directory_iterator(db_dir)) {
      if (e.path().filename().string().rfind(".results.db.creating-", 0) == 0) ++temp_left;
    }
    if (!fs::exists(db)) {
      ++no_file;
      continue;
    }
    ++complete;
    try {
      store::ResultsReader reader(db);
      reader.list_runs();
    } catch (const std::exception& e) {
      ++refused_by_reader;
      ADD_FAILURE() << "kill " << i << ": the reader refused the file: " << e.what();
    }
    if (run_command(binary("hilstand") + " runs --db " + db + " > /dev/null 2>&1") != 0) {
      ++refused_by_runs;
      ADD_FAILURE() << "kill " << i << ": `hilstand runs` refused the file";
    }
  }
  std::cout << "kills during creation: " << kKills << " tried, " << killed << " killed by SIGKILL; " << no_file
            << " left no file, " << complete << " a file; refused by the reader " << refused_by_reader
            << ", by `hilstand runs` " << refused_by_runs << "; " << temp_left
            << " temporary files left by a killed creation\n";
  RecordProperty("kills", kKills);
  RecordProperty("refused", refused_by_reader + refused_by_runs);
  EXPECT_EQ(refused_by_reader, 0);
  EXPECT_EQ(refused_by_runs, 0);
  EXPECT_GT(killed, kKills / 2);  // the runs were still going when killed, not finished
  EXPECT_GT(temp_left, 0);        // some kills did land in the middle of a creation

  // The next writer of each directory removes what a killed creation left and opens (or creates) the file.
  for (int i = 0; i < kKills; ++i) {
    const fs::path db_dir = dir.file("db" + std::to_string(i));
    { store::ResultsStore store((db_dir / "results.db").string()); }
    for (const auto& e : fs::directory_iterator(db_dir)) {
      EXPECT_NE(e.path().filename().string().rfind(".results.db.creating-", 0), 0u) << e.path();
    }
  }
}

}  // namespace
}  // namespace hilstand::e2e
