#pragma once
// The run state machine. Every run goes idle -> preparing -> running ->
// stopping -> one of finished / aborted / failed; a run that fails or is
// aborted while preparing still passes through stopping, because stopping is
// where the output is switched off and the relays opened.
//
//   idle ──> preparing ──> running ──> stopping ──> finished
//                │                        ^   └───> aborted
//                └────────────────────────┘   └───> failed

#include <string_view>

namespace hilstand {

enum class RunState { kIdle, kPreparing, kRunning, kStopping, kFinished, kAborted, kFailed };

std::string_view to_string(RunState s);
bool is_terminal(RunState s);
bool transition_allowed(RunState from, RunState to);

class RunStateMachine {
 public:
  RunState state() const { return state_; }
  // Moves to `to` and returns true, or returns false and stays put when the
  // transition is not allowed (the caller decides whether that is a bug).
  bool transition(RunState to);

 private:
  RunState state_ = RunState::kIdle;
};

}  // namespace hilstand
