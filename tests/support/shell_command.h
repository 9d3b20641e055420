#pragma once
// Runs a shell command line for the command-line tests: its exit status and
// its output, stdout and stderr together.

#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <string>

namespace hilstand::testing {

struct CommandResult {
  int status = -1;     // the exit status; -1 when it did not exit normally
  std::string output;  // stdout and stderr together
};

inline CommandResult run_shell(const std::string& command_line) {
  const std::string cmd = command_line + " 2>&1";
  CommandResult r;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return r;
  std::array<char, 4096> buffer{};
  while (const auto n = fread(buffer.data(), 1, buffer.size(), p)) r.output.append(buffer.data(), n);
  const int w = pclose(p);
  r.status = WIFEXITED(w) ? WEXITSTATUS(w) : -1;
  return r;
}

}  // namespace hilstand::testing
