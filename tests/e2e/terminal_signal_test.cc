// Ctrl-C in a terminal goes to the whole foreground process group: hilstand
// and the hilstand-sim it started. The simulated stand must not die under the
// stop (that left every Ctrl-C'd simulated run `unsafe_stop`): the simulator
// runs in its own process group, and hilstand stops it after the stand is safe.
// And a controller killed outright (SIGKILL: no stop at all) leaves no
// simulator behind.

#include <gmock/gmock.h>

#include "support/proc_stat.h"

#include "e2e_fixture.h"

namespace hilstand::e2e {
namespace {

using ::testing::HasSubstr;

using testing::children_named;
using testing::wait_for_exit;

TEST(TerminalSignal, CtrlCToTheWholeForegroundGroupAbortsASimulatedRunSafely) {
  TempDir dir;
  ::setenv("HILSTAND_STATE_DIR", dir.file("state").c_str(), 1);  // this test's own unsafe-stand markers
  const std::string db = dir.file("results.db");
  Child::Options group;
  group.own_process_group = true;
  auto run = start_hilstand_run(dir, source("experiments/paper-nominal.toml"), db, {"--real-time", "--quiet"}, group);
  // Running: samples committed (batches every 0.5 s of run time).
  const auto deadline = Clock::now() + 30s;
  double samples = 0;
  while (Clock::now() < deadline) {
    try {
      if (fs::exists(db)) samples = scalar_double(db, "SELECT count(*) FROM samples");
    } catch (const std::exception&) {
      // Not created yet, or being created.
    }
    if (samples >= 10) break;
    std::this_thread::sleep_for(50ms);
  }
  ASSERT_GE(samples, 10) << run->output();
  run->signal_group(SIGINT);
  EXPECT_EQ(run->wait(20s), 3) << run->output();
  const auto all = runs(db);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kAborted) << all[0].reason;
  EXPECT_THAT(all[0].reason, HasSubstr("operator stop"));
  EXPECT_THAT(all[0].reason, ::testing::Not(HasSubstr("UNSAFE")));
  ::unsetenv("HILSTAND_STATE_DIR");
}

TEST(ControllerKilled, TheSimulatorItStartedExitsToo) {
  TempDir dir;
  ::setenv("HILSTAND_STATE_DIR", dir.file("state").c_str(), 1);
  auto run = start_hilstand_run(dir, source("experiments/paper-nominal.toml"), dir.file("results.db"),
                                {"--real-time", "--quiet"});
  std::vector<pid_t> sims;
  for (const auto deadline = Clock::now() + 30s; sims.empty() && Clock::now() < deadline;) {
    sims = children_named(run->pid(), "hilstand-sim");
    if (sims.empty()) std::this_thread::sleep_for(20ms);
  }
  ASSERT_EQ(sims.size(), 1u) << run->output();
  run->signal(SIGKILL);
  EXPECT_EQ(run->wait(10s), -SIGKILL);
  const bool gone = wait_for_exit(sims[0], 20s);
  EXPECT_TRUE(gone) << "hilstand-sim " << sims[0] << " outlived the controller that started it";
  if (!gone) ::kill(sims[0], SIGKILL);
  ::unsetenv("HILSTAND_STATE_DIR");
}

}  // namespace
}  // namespace hilstand::e2e
