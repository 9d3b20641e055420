#include "runner/run_state.h"

#include <gtest/gtest.h>

#include <set>
#include <utility>

namespace hilstand {
namespace {

constexpr RunState kAll[] = {RunState::kIdle,     RunState::kPreparing, RunState::kRunning, RunState::kStopping,
                             RunState::kFinished, RunState::kAborted,   RunState::kFailed};

// Every pair, allowed or not, against the table in run_state.h.
TEST(RunState, TransitionTable) {
  const std::set<std::pair<RunState, RunState>> allowed = {
      {RunState::kIdle, RunState::kPreparing},     {RunState::kPreparing, RunState::kRunning},
      {RunState::kPreparing, RunState::kStopping}, {RunState::kRunning, RunState::kStopping},
      {RunState::kStopping, RunState::kFinished},  {RunState::kStopping, RunState::kAborted},
      {RunState::kStopping, RunState::kFailed},
  };
  for (RunState from : kAll) {
    for (RunState to : kAll) {
      EXPECT_EQ(transition_allowed(from, to), allowed.count({from, to}) == 1)
          << to_string(from) << " -> " << to_string(to);
    }
  }
}

TEST(RunState, MachineRefusesIllegalTransitionsAndStaysPut) {
  RunStateMachine m;
  EXPECT_FALSE(m.transition(RunState::kRunning));  // no current before preparing
  EXPECT_EQ(m.state(), RunState::kIdle);
  EXPECT_TRUE(m.transition(RunState::kPreparing));
  EXPECT_FALSE(m.transition(RunState::kFinished));  // never skip the safe stop
  EXPECT_EQ(m.state(), RunState::kPreparing);
  EXPECT_TRUE(m.transition(RunState::kRunning));
  EXPECT_TRUE(m.transition(RunState::kStopping));
  EXPECT_TRUE(m.transition(RunState::kAborted));
  for (RunState to : kAll) EXPECT_FALSE(m.transition(to)) << to_string(to);  // terminal is final
  EXPECT_EQ(m.state(), RunState::kAborted);
}

TEST(RunState, TerminalStates) {
  EXPECT_TRUE(is_terminal(RunState::kFinished));
  EXPECT_TRUE(is_terminal(RunState::kAborted));
  EXPECT_TRUE(is_terminal(RunState::kFailed));
  EXPECT_FALSE(is_terminal(RunState::kStopping));
}

}  // namespace
}  // namespace hilstand
