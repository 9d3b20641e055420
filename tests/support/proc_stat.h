#pragma once
// What /proc says of a process: its command, state and parent, for tests that
// check which processes a run leaves behind.

#include <dirent.h>
#include <poll.h>
#include <sys/syscall.h>
#include <sys/types.h>
#include <unistd.h>

#include <chrono>

#include <cerrno>
#include <cstdlib>
#include <fstream>
#include <iterator>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

namespace hilstand::testing {

// /proc/PID/stat: "pid (comm) state ppid ...".
struct ProcStat {
  std::string comm;
  char state = '?';
  pid_t ppid = 0;
};

inline std::optional<ProcStat> proc_stat(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  const auto open = text.find('('), close = text.rfind(')');
  if (open == std::string::npos || close == std::string::npos || close < open) return std::nullopt;
  ProcStat s;
  s.comm = text.substr(open + 1, close - open - 1);
  std::istringstream rest(text.substr(close + 1));
  rest >> s.state >> s.ppid;
  return s;
}

// The children of `parent` whose command is `comm`.
inline std::vector<pid_t> children_named(pid_t parent, const std::string& comm) {
  std::vector<pid_t> found;
  DIR* proc = ::opendir("/proc");
  if (!proc) return found;
  while (const dirent* e = ::readdir(proc)) {
    char* end = nullptr;
    const long pid = std::strtol(e->d_name, &end, 10);
    if (pid <= 0 || *end != '\0') continue;
    const auto s = proc_stat(static_cast<pid_t>(pid));
    if (s && s->ppid == parent && s->comm == comm) found.push_back(static_cast<pid_t>(pid));
  }
  ::closedir(proc);
  return found;
}

// Gone, or a zombie nobody has reaped yet (a container's init may never).
inline bool has_exited(pid_t pid) {
  const auto s = proc_stat(pid);
  return !s || s->state == 'Z' || s->state == 'X';
}

// Waits for `pid` (any process, not only a child) to exit: a pidfd becomes
// readable when the process terminates, so this wakes on the exit itself.
// True if it has exited within `timeout`.
inline bool wait_for_exit(pid_t pid, std::chrono::milliseconds timeout) {
  // The system call itself: glibc 2.36's <sys/pidfd.h> declares pidfd_open without C linkage.
  const int fd = static_cast<int>(::syscall(SYS_pidfd_open, pid, 0));
  if (fd < 0) return has_exited(pid);  // ESRCH: already gone and reaped
  pollfd p{fd, POLLIN, 0};
  int n;
  do {
    n = ::poll(&p, 1, static_cast<int>(timeout.count()));
  } while (n < 0 && errno == EINTR);
  ::close(fd);
  return n > 0;
}

}  // namespace hilstand::testing
