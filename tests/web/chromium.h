#pragma once
// Headless Chromium (Debian's `chromium`) driven over the DevTools protocol on
// --remote-debugging-pipe: commands on fd 3, replies and events on fd 4, each
// a JSON message ended by a NUL. Enough of the protocol to open pages, read
// them with Runtime.evaluate, click, and take screenshots (Page.captureScreenshot).

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <openssl/evp.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <stdexcept>
#include <string>
#include <thread>

namespace hilstand::web::testing {

inline std::string chromium_path() {
  if (const char* env = std::getenv("HILSTAND_CHROMIUM")) return env;
  for (const char* p : {"/usr/bin/chromium", "/usr/bin/chromium-browser"}) {
    if (std::filesystem::exists(p)) return p;
  }
  return {};
}

class Chromium {
 public:
  using json = nlohmann::json;

  Chromium(const std::string& executable, const std::filesystem::path& profile, const std::string& log_path,
           int width = 1300, int height = 2200) {
    int to[2], from[2];
    if (::pipe2(to, O_CLOEXEC) != 0 || ::pipe2(from, O_CLOEXEC) != 0) throw std::runtime_error("pipe2 failed");
    const std::string size = fmt::format("--window-size={},{}", width, height);
    const std::string dir = fmt::format("--user-data-dir={}", profile.string());
    std::vector<std::string> argv = {executable, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                                     "--no-first-run", "--disable-background-networking", "--disable-component-update",
                                     "--disable-sync", "--disable-extensions", "--hide-scrollbars",
                                     "--remote-debugging-pipe", size, dir, "about:blank"};
    pid_ = ::fork();
    if (pid_ == 0) {
      const int in = ::fcntl(to[0], F_DUPFD_CLOEXEC, 10), out = ::fcntl(from[1], F_DUPFD_CLOEXEC, 10);
      ::dup2(in, 3);
      ::dup2(out, 4);
      const int log = ::open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
      if (log >= 0) {
        ::dup2(log, STDOUT_FILENO);
        ::dup2(log, STDERR_FILENO);
      }
      std::vector<char*> args;
      for (auto& a : argv) args.push_back(a.data());
      args.push_back(nullptr);
      ::execv(args[0], args.data());
      ::_exit(127);
    }
    ::close(to[0]);
    ::close(from[1]);
    write_fd_ = to[1];
    read_fd_ = from[0];
  }
  ~Chromium() {
    try {
      call("Browser.close", json::object(), "", std::chrono::seconds(5));
    } catch (const std::exception&) {
      // It may be gone already; it is killed below either way.
    }
    ::close(write_fd_);
    ::close(read_fd_);
    for (int i = 0; i < 100; ++i) {
      if (::waitpid(pid_, nullptr, WNOHANG) == pid_) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ::kill(pid_, SIGKILL);
    ::waitpid(pid_, nullptr, 0);
  }
  Chromium(const Chromium&) = delete;
  Chromium& operator=(const Chromium&) = delete;

  // Sends a command and returns its result; throws on an error reply or a timeout.
  json call(const std::string& method, const json& params, const std::string& session = "",
            std::chrono::milliseconds timeout = std::chrono::seconds(30)) {
    const int id = ++last_id_;
    json msg = {{"id", id}, {"method", method}, {"params", params}};
    if (!session.empty()) msg["sessionId"] = session;
    std::string bytes = msg.dump();
    bytes.push_back('\0');
    for (std::size_t done = 0; done < bytes.size();) {
      const ssize_t n = ::write(write_fd_, bytes.data() + done, bytes.size() - done);
      if (n <= 0) throw std::runtime_error(fmt::format("Chromium's pipe is closed ({})", method));
      done += static_cast<std::size_t>(n);
    }
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    for (;;) {
      json reply = next_message(deadline, method);
      if (reply.value("id", -1) != id) continue;  // an event, or another reply
      if (reply.contains("error")) throw std::runtime_error(method + ": " + reply["error"].dump());
      return reply["result"];
    }
  }

  // A new page (tab) at about:blank; returns its session id.
  std::string open_page() {
    const json target = call("Target.createTarget", {{"url", "about:blank"}});
    const json attached = call("Target.attachToTarget", {{"targetId", target["targetId"]}, {"flatten", true}});
    const std::string session = attached["sessionId"];
    call("Page.enable", json::object(), session);
    call("Runtime.enable", json::object(), session);
    targets_[session] = target["targetId"];
    return session;
  }
  void close_page(const std::string& session) {
    call("Target.closeTarget", {{"targetId", targets_.at(session)}});
    targets_.erase(session);
  }
  void navigate(const std::string& session, const std::string& url) {
    call("Page.navigate", {{"url", url}}, session);
  }
  // The value of a JavaScript expression in the page (promises awaited).
  json evaluate(const std::string& session, const std::string& expression) {
    const json r = call("Runtime.evaluate", {{"expression", expression}, {"returnByValue", true}, {"awaitPromise", true}},
                        session);
    if (r.contains("exceptionDetails")) throw std::runtime_error(fmt::format("in the page: {}", r["exceptionDetails"].dump()));
    return r["result"].value("value", json());
  }
  // Polls `expression` until it is true; false after `timeout`.
  bool wait_for(const std::string& session, const std::string& expression, std::chrono::milliseconds timeout) {
    const auto deadline = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < deadline) {
      // Not there yet (a page still loading) is false, not an error.
      const json v = evaluate(session, fmt::format("(() => {{ try {{ return Boolean({}); }} catch (e) {{ return false; }} }})()", expression));
      if (v.is_boolean() && v.get<bool>()) return true;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    return false;
  }
  // A PNG of the page's viewport, written to `path`; returns its size in bytes.
  std::size_t screenshot(const std::string& session, const std::filesystem::path& path) {
    const json r = call("Page.captureScreenshot", {{"format", "png"}}, session);
    const std::string png = base64_decode(r["data"].get<std::string>());
    std::ofstream(path, std::ios::binary | std::ios::trunc) << png;
    return png.size();
  }

 private:
  json next_message(std::chrono::steady_clock::time_point deadline, const std::string& method) {
    for (;;) {
      const auto nul = buffer_.find('\0');
      if (nul != std::string::npos) {
        std::string text = buffer_.substr(0, nul);
        buffer_.erase(0, nul + 1);
        return json::parse(text);
      }
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
      if (left.count() <= 0) throw std::runtime_error(fmt::format("Chromium did not answer {} in time", method));
      pollfd p{read_fd_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
      char buf[65536];
      const ssize_t n = ::read(read_fd_, buf, sizeof buf);
      if (n <= 0) throw std::runtime_error(fmt::format("Chromium closed its pipe (waiting for {})", method));
      buffer_.append(buf, static_cast<std::size_t>(n));
    }
  }
  static std::string base64_decode(const std::string& in) {
    std::string out(in.size() / 4 * 3 + 3, '\0');
    const int n = EVP_DecodeBlock(reinterpret_cast<unsigned char*>(out.data()),
                                  reinterpret_cast<const unsigned char*>(in.data()), static_cast<int>(in.size()));
    if (n < 0) throw std::runtime_error("bad base64 from Chromium");
    std::size_t size = static_cast<std::size_t>(n);
    for (auto it = in.rbegin(); it != in.rend() && *it == '='; ++it) --size;  // EVP_DecodeBlock counts the padding
    out.resize(size);
    return out;
  }

  pid_t pid_ = -1;
  int write_fd_ = -1, read_fd_ = -1;
  int last_id_ = 0;
  std::string buffer_;
  std::map<std::string, std::string> targets_;  // session id -> target id
};

}  // namespace hilstand::web::testing
