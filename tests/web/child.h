#pragma once
// build/bin/hilstand as a child process for the live view's tests and
// benchmarks: its output in a log file, the address it prints read back.

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

namespace hilstand::web::testing {

inline std::string binary(const std::string& name) { return fmt::format("{}/bin/{}", HILSTAND_BINARY_DIR, name); }
inline std::string source(const std::string& rel) { return fmt::format("{}/{}", HILSTAND_SOURCE_DIR, rel); }

inline std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

class Child {
 public:
  Child(const std::vector<std::string>& argv, std::string log) : log_(std::move(log)) {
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
      std::vector<char*> args;
      for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
      args.push_back(nullptr);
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
  std::string output() const { return read_text(log_); }
  bool running() {
    if (reaped_) return false;
    int w = 0;
    if (::waitpid(pid_, &w, WNOHANG) == pid_) {
      reaped_ = true;
      status_ = WIFEXITED(w) ? WEXITSTATUS(w) : -WTERMSIG(w);
    }
    return !reaped_;
  }
  // The exit status (-signal when killed by one); -1000 when it did not end in time (then killed).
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
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return status_;
  }
  // The live view's address, once printed ("http://127.0.0.1:PORT/?token=..."); empty after `timeout`.
  std::string wait_for_url(std::chrono::milliseconds timeout) {
    const std::regex url(R"(http://127\.0\.0\.1:[0-9]+/\?token=[0-9a-f]+)");
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline && running()) {
      std::smatch m;
      const std::string text = output();
      if (std::regex_search(text, m, url)) return m.str();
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

// "http://127.0.0.1:PORT/?token=T" -> PORT and T.
inline unsigned short url_port(const std::string& url) {
  const auto colon = url.find(':', 7);
  return static_cast<unsigned short>(std::stoi(url.substr(colon + 1)));
}
inline std::string url_token(const std::string& url) { return url.substr(url.find("token=") + 6); }

// A short experiment on the simulated rig: the first `seconds` of the paper's
// sample flight, 1 ohm across the packs from `parasitic_at_s`, a prediction
// every 5 s; written into `dir` with absolute paths.
inline std::string short_experiment(const std::string& dir, double seconds, double parasitic_at_s) {
  std::ifstream in(source("profiles/currents/edge540-sample-b12.csv"));
  std::string line, csv;
  std::getline(in, line);
  csv = line + "\n";
  while (std::getline(in, line)) {
    if (std::stod(line.substr(0, line.find(','))) > seconds + 1e-6) break;
    csv += line + "\n";
  }
  std::ofstream(fmt::format("{}/profile.csv", dir)) << csv;
  std::string text = read_text(source("experiments/paper-rp1.toml"));
  text = std::regex_replace(text, std::regex("\"\\.\\./profiles/currents/[^\"]*\""), fmt::format("\"{}/profile.csv\"", dir));
  text = std::regex_replace(text, std::regex("\"\\.\\./profiles/"), fmt::format("\"{}", source("profiles/")));
  text = std::regex_replace(text, std::regex("at = \\{ value = 200,"), fmt::format("at = {{ value = {},", parasitic_at_s));
  text = std::regex_replace(text, std::regex("prediction_interval = \\{ value = [0-9.]+"), "prediction_interval = { value = 5");
  const std::string path = fmt::format("{}/experiment.toml", dir);
  std::ofstream(path) << text;
  return path;
}

}  // namespace hilstand::web::testing
