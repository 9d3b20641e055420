#include "runner/run_state.h"

namespace hilstand {

std::string_view to_string(RunState s) {
  switch (s) {
    case RunState::kIdle: return "idle";
    case RunState::kPreparing: return "preparing";
    case RunState::kRunning: return "running";
    case RunState::kStopping: return "stopping";
    case RunState::kFinished: return "finished";
    case RunState::kAborted: return "aborted";
    case RunState::kFailed: return "failed";
  }
  return "unknown";
}

bool is_terminal(RunState s) {
  return s == RunState::kFinished || s == RunState::kAborted || s == RunState::kFailed;
}

bool transition_allowed(RunState from, RunState to) {
  switch (from) {
    case RunState::kIdle: return to == RunState::kPreparing;
    case RunState::kPreparing: return to == RunState::kRunning || to == RunState::kStopping;
    case RunState::kRunning: return to == RunState::kStopping;
    case RunState::kStopping: return is_terminal(to);
    case RunState::kFinished:
    case RunState::kAborted:
    case RunState::kFailed: return false;
  }
  return false;
}

bool RunStateMachine::transition(RunState to) {
  if (!transition_allowed(state_, to)) return false;
  state_ = to;
  return true;
}

}  // namespace hilstand
