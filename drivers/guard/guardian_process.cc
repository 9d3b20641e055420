#include "guard/guardian_process.h"

#include <fcntl.h>
#include <poll.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>
#include <string_view>
#include <thread>

extern char** environ;

namespace hilstand::guard {

GuardianProcess::GuardianProcess(const std::string& executable, const std::vector<std::string>& args,
                                 std::chrono::milliseconds ready_timeout)
    : executable_(executable) {
  int in_fds[2], out_fds[2];
  if (pipe2(in_fds, O_CLOEXEC) != 0) throw std::runtime_error(fmt::format("pipe: {}", std::strerror(errno)));
  UniqueFd child_in(in_fds[0]);
  control_.reset(in_fds[1]);
  if (pipe2(out_fds, O_CLOEXEC) != 0) throw std::runtime_error(fmt::format("pipe: {}", std::strerror(errno)));
  status_.reset(out_fds[0]);
  UniqueFd child_out(out_fds[1]);

  std::vector<std::string> all = args;
  std::vector<char*> argv;
  argv.push_back(const_cast<char*>(executable.c_str()));
  for (auto& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawnattr_t attributes;
  posix_spawn_file_actions_init(&actions);
  posix_spawnattr_init(&attributes);
  posix_spawn_file_actions_adddup2(&actions, child_in.get(), STDIN_FILENO);
  posix_spawn_file_actions_adddup2(&actions, child_out.get(), STDOUT_FILENO);
  // Its own process group, so a terminal's Ctrl-C reaches only the controller
  // (which stops the stand and then says "done"); no signal blocked (the
  // controller blocks its stop signals to take them with sigwait), SIGTERM at
  // its default action.
  sigset_t none, defaults;
  sigemptyset(&none);
  sigemptyset(&defaults);
  sigaddset(&defaults, SIGTERM);
  posix_spawnattr_setpgroup(&attributes, 0);
  posix_spawnattr_setsigmask(&attributes, &none);
  posix_spawnattr_setsigdefault(&attributes, &defaults);
  posix_spawnattr_setflags(&attributes, POSIX_SPAWN_SETPGROUP | POSIX_SPAWN_SETSIGMASK | POSIX_SPAWN_SETSIGDEF);
  const int spawned = posix_spawn(&pid_, executable.c_str(), &actions, &attributes, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  posix_spawnattr_destroy(&attributes);
  if (spawned != 0) {
    pid_ = -1;
    throw std::runtime_error(fmt::format("starting the guardian {}: {}", executable, std::strerror(spawned)));
  }
  child_in.reset();
  child_out.reset();

  std::string said;
  const auto deadline = std::chrono::steady_clock::now() + ready_timeout;
  for (;;) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    pollfd p{status_.get(), POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
    char buf[512];
    const ssize_t n = ::read(status_.get(), buf, sizeof buf);
    if (n <= 0) break;
    said.append(buf, static_cast<std::size_t>(n));
    if (said.find('\n') != std::string::npos) break;
  }
  if (said.rfind("ready\n", 0) == 0) return;
  constexpr std::string_view kProxy = "ready relay-proxy ";
  if (said.rfind(kProxy, 0) == 0) {
    relay_proxy_uri_ = said.substr(kProxy.size(), said.find('\n') - kProxy.size());
    return;
  }
  std::string why = said.substr(0, said.find('\n'));
  if (why.rfind("error ", 0) == 0) why = why.substr(6);
  control_.reset();
  const int status = reap(std::chrono::milliseconds(500));
  throw std::runtime_error(why.empty() ? fmt::format("the guardian {} did not become ready within {} ms (exit status {})",
                                                     executable, ready_timeout.count(), status)
                                       : fmt::format("the guardian could not start: {}", why));
}

GuardianProcess::~GuardianProcess() {
  control_.reset();  // without "done": the guardian makes the stand safe itself
  reap(std::chrono::seconds(2));
}

void GuardianProcess::send(const std::string& line) {
  if (!control_) return;
  const std::string text = line + "\n";
  // A guardian gone makes the write fail with EPIPE and raise SIGPIPE, whose
  // default action would kill the controller: SIGPIPE is blocked in this
  // thread for the write and a pending one taken back. (A guardian gone is
  // seen by lost().)
  sigset_t pipe_set, old;
  sigemptyset(&pipe_set);
  sigaddset(&pipe_set, SIGPIPE);
  pthread_sigmask(SIG_BLOCK, &pipe_set, &old);
  const ssize_t n = ::write(control_.get(), text.data(), text.size());
  if (n < 0 && errno == EPIPE) {
    const timespec zero{0, 0};
    while (sigtimedwait(&pipe_set, nullptr, &zero) == SIGPIPE) {
    }
  }
  pthread_sigmask(SIG_SETMASK, &old, nullptr);
}

void GuardianProcess::run_started(std::int64_t run_id) { send(fmt::format("run {}", run_id)); }

int GuardianProcess::done(std::chrono::milliseconds wait) {
  send("done");
  control_.reset();
  return reap(wait);
}

std::optional<std::string> GuardianProcess::lost() {
  if (pid_ <= 0) return "the guardian was not started";
  if (!reaped_) {
    pollfd p{status_.get(), POLLIN, 0};
    if (::poll(&p, 1, 0) <= 0) return std::nullopt;
    char buf[256];
    if (::read(status_.get(), buf, sizeof buf) > 0) return std::nullopt;  // it said something more: still there
    reap(std::chrono::milliseconds(200));
  }
  return fmt::format("the guardian {} (pid {}) has exited ({}): the relays would not be opened if the controller "
                     "died now",
                     executable_, pid_,
                     exit_status_ < 0 ? fmt::format("signal {}", -exit_status_) : fmt::format("status {}", exit_status_));
}

int GuardianProcess::reap(std::chrono::milliseconds wait) {
  if (pid_ <= 0 || reaped_) return exit_status_;
  const auto deadline = std::chrono::steady_clock::now() + wait;
  for (;;) {
    int status = 0;
    const pid_t r = ::waitpid(pid_, &status, WNOHANG);
    if (r == pid_) {
      reaped_ = true;
      exit_status_ = WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
      return exit_status_;
    }
    if (std::chrono::steady_clock::now() >= deadline) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  ::kill(pid_, SIGKILL);
  int status = 0;
  ::waitpid(pid_, &status, 0);
  reaped_ = true;
  exit_status_ = -SIGKILL;
  return exit_status_;
}

}  // namespace hilstand::guard
