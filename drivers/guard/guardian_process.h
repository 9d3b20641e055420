#pragma once
// The controller's side of a guardian (guardian.h): starts hilstand-guard in
// its own process group with a pipe as its stdin (the controller keeps the
// write end, close-on-exec, so no other child holds it) and one as its
// stdout, waits for "ready", tells it the run's id, and at the end "done".
// lost() says, without blocking, whether the guardian has gone: the
// controller then stops the run safely itself.

#include <sys/types.h>

#include <chrono>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "common/unique_fd.h"

namespace hilstand::guard {

class GuardianProcess {
 public:
  // Starts `executable` with `args` and waits up to `ready_timeout` for
  // "ready". Throws std::runtime_error with what the guardian said (its
  // "error ..." line) or why it could not start.
  GuardianProcess(const std::string& executable, const std::vector<std::string>& args,
                  std::chrono::milliseconds ready_timeout = std::chrono::seconds(5));
  // Without done(): the pipe closes, so the guardian acts as on a lost
  // controller (opens every relay, records it); waited for up to 2 s.
  ~GuardianProcess();
  GuardianProcess(const GuardianProcess&) = delete;
  GuardianProcess& operator=(const GuardianProcess&) = delete;

  pid_t pid() const { return pid_; }
  // In proxy mode (guardian.h), the relay board's line as the guardian offers
  // it to the controller (serial:///dev/pts/N); empty otherwise.
  const std::string& relay_proxy_uri() const { return relay_proxy_uri_; }
  void run_started(std::int64_t run_id);
  // The stop made the stand safe: the guardian exits touching nothing.
  // Waits up to `wait` for it to exit; returns its exit status (or -signal).
  int done(std::chrono::milliseconds wait = std::chrono::seconds(2));
  // Why the guardian is gone ("hilstand-guard (pid N) exited (status S)"),
  // or nothing while it runs. Never blocks.
  std::optional<std::string> lost();

 private:
  void send(const std::string& line);
  int reap(std::chrono::milliseconds wait);

  std::string executable_;
  std::string relay_proxy_uri_;
  pid_t pid_ = -1;
  UniqueFd control_;  // the guardian's stdin: ours to write
  UniqueFd status_;   // its stdout: end of file when it is gone
  bool reaped_ = false;
  int exit_status_ = 0;
};

}  // namespace hilstand::guard
