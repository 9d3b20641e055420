#include "process/sim_process.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

extern char** environ;

namespace hilstand {
namespace {

bool starts_with(const std::string& s, const char* prefix) { return s.rfind(prefix, 0) == 0; }

}  // namespace

SimProcess::SimProcess(const std::string& executable, const std::vector<std::string>& args,
                       std::chrono::milliseconds ready_timeout, bool die_with_parent) {
  int pipe_fds[2];
  if (pipe2(pipe_fds, O_CLOEXEC) != 0) throw std::runtime_error(fmt::format("pipe: {}", std::strerror(errno)));
  const pid_t parent = getpid();
  pid_ = fork();
  if (pid_ < 0) {
    close(pipe_fds[0]);
    close(pipe_fds[1]);
    throw std::runtime_error(fmt::format("fork: {}", std::strerror(errno)));
  }
  if (pid_ == 0) {
    // Child: only async-signal-safe calls until exec.
    if (die_with_parent) {
      prctl(PR_SET_PDEATHSIG, SIGTERM);
      if (getppid() != parent) _exit(127);
    }
    // Its own process group: a terminal's Ctrl-C goes to the whole foreground
    // group, and must reach only hilstand, which stops the stand safely and
    // then the simulator, not kill the simulated stand under a running stop.
    setpgid(0, 0);
    // A parent that takes its signals with sigwait blocks them; the simulator
    // must see SIGTERM.
    sigset_t none;
    sigemptyset(&none);
    sigprocmask(SIG_SETMASK, &none, nullptr);
    dup2(pipe_fds[1], STDOUT_FILENO);
    dup2(pipe_fds[1], STDERR_FILENO);
    std::vector<char*> argv;
    argv.push_back(const_cast<char*>(executable.c_str()));
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    execv(executable.c_str(), argv.data());
    const char msg[] = "hilstand-sim: exec failed\n";
    (void)!write(STDERR_FILENO, msg, sizeof msg - 1);
    _exit(127);
  }
  close(pipe_fds[1]);
  stdout_fd_ = pipe_fds[0];

  std::string output, line;
  const auto deadline = std::chrono::steady_clock::now() + ready_timeout;
  bool ready = false;
  while (!ready) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) break;
    pollfd pfd{stdout_fd_, POLLIN, 0};
    if (poll(&pfd, 1, static_cast<int>(left.count())) <= 0) continue;
    char buffer[512];
    const ssize_t n = read(stdout_fd_, buffer, sizeof buffer);
    if (n <= 0) break;  // the child closed its output: it has exited
    for (ssize_t i = 0; i < n; ++i) {
      const char c = buffer[i];
      output += c;
      if (c != '\n') {
        line += c;
        continue;
      }
      if (starts_with(line, "cycler ")) addresses_.cycler.push_back(line.substr(7));
      if (starts_with(line, "relay ")) addresses_.relay.push_back(line.substr(6));
      if (line == "ready") ready = true;
      line.clear();
    }
  }
  if (!ready) {
    const int status = stop(std::chrono::milliseconds(500));
    throw std::runtime_error(fmt::format("{} did not become ready within {} ms (exit status {}); it printed:\n{}",
                                         executable, ready_timeout.count(), status, output));
  }
  drain_ = std::thread([fd = stdout_fd_] {
    char buffer[4096];
    while (read(fd, buffer, sizeof buffer) > 0) {
    }
  });
}

bool SimProcess::running() {
  if (reaped_ || pid_ <= 0) return false;
  int status = 0;
  const pid_t r = waitpid(pid_, &status, WNOHANG);
  if (r == pid_) {
    reaped_ = true;
    exit_status_ = WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status);
    return false;
  }
  return true;
}

int SimProcess::stop(std::chrono::milliseconds grace) {
  if (pid_ > 0 && !reaped_) {
    kill(pid_, SIGTERM);
    const auto deadline = std::chrono::steady_clock::now() + grace;
    while (running() && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    if (running()) {
      kill(pid_, SIGKILL);
      int status = 0;
      waitpid(pid_, &status, 0);
      reaped_ = true;
      exit_status_ = -SIGKILL;
    }
  }
  if (drain_.joinable()) drain_.join();  // the pipe closes when the child is gone
  if (stdout_fd_ >= 0) {
    close(stdout_fd_);
    stdout_fd_ = -1;
  }
  return exit_status_;
}

SimProcess::~SimProcess() { stop(); }

}  // namespace hilstand
