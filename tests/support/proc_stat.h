#pragma once
// What /proc says of a process: its command, state and parent, for tests that
// check which processes a run leaves behind.

#include <dirent.h>
#include <sys/types.h>

#include <cstdlib>
#include <fstream>
#include <iterator>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

namespace hilstand::testing_support {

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

}  // namespace hilstand::testing_support
