#pragma once
// A program the tests start (build/bin/hilstand, hilstand-sim, ...) as a child
// process, with stdout and stderr in one log file; waited for with a deadline,
// killed when the test ends.

#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <optional>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "support/paths.h"

namespace hilstand::testing {

// How to start a Child. Outside the class: a nested struct with default
// member initializers cannot be the default argument of its class's constructor.
struct ChildOptions {
  std::optional<rlim_t> file_size_limit_bytes;  // RLIMIT_FSIZE, as `ulimit -f` would set
  bool own_process_group = false;               // as a shell's foreground job: signal_group() reaches its children too
};

class Child {
 public:
  using Options = ChildOptions;

  Child(const std::vector<std::string>& argv, std::string log_path, Options options = {}) : log_(std::move(log_path)) {
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    pid_ = ::fork();
    if (pid_ == 0) {
      FILE* out = std::fopen(log_.c_str(), "w");
      if (out) {
        ::dup2(fileno(out), STDOUT_FILENO);
        ::dup2(fileno(out), STDERR_FILENO);
      }
      sigset_t none;
      sigemptyset(&none);
      ::sigprocmask(SIG_SETMASK, &none, nullptr);
      for (int sig : {SIGINT, SIGTERM, SIGXFSZ, SIGPIPE}) ::signal(sig, SIG_DFL);
      if (options.own_process_group) ::setpgid(0, 0);
      if (options.file_size_limit_bytes) {
        rlimit limit{*options.file_size_limit_bytes, *options.file_size_limit_bytes};
        ::setrlimit(RLIMIT_FSIZE, &limit);
      }
      ::execv(args[0], args.data());
      ::_exit(127);
    }
  }
  ~Child() {
    if (pid_ > 0 && !reaped_) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  pid_t pid() const { return pid_; }
  void signal(int sig) const { ::kill(pid_, sig); }
  // To the child's whole process group, as a terminal sends Ctrl-C (needs own_process_group).
  void signal_group(int sig) const { ::kill(-pid_, sig); }

  // The exit status, -signal when killed by one; -1000 when it did not end in
  // time (it is then killed).
  int wait(std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (running()) {
      if (std::chrono::steady_clock::now() > deadline) {
        ::kill(pid_, SIGKILL);
        ::waitpid(pid_, nullptr, 0);
        reaped_ = true;
        status_ = -1000;
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return status_;
  }
  bool running() {
    if (reaped_) return false;
    int w = 0;
    if (::waitpid(pid_, &w, WNOHANG) == pid_) {
      reaped_ = true;
      status_ = WIFEXITED(w) ? WEXITSTATUS(w) : -WTERMSIG(w);
    }
    return !reaped_;
  }
  std::string output() const { return read_text(log_); }

  // The first match of `pattern` in the output, once it is there; empty when
  // the child ends or `timeout` passes first.
  std::string wait_for_output(const std::regex& pattern, std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline && running()) {
      std::smatch m;
      const std::string text = output();
      if (std::regex_search(text, m, pattern)) return m.str();
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return {};
  }

 private:
  std::string log_;
  pid_t pid_ = -1;
  bool reaped_ = false;
  int status_ = 0;
};

}  // namespace hilstand::testing
