#pragma once
// Plain POSIX clients of the live view for tests and benchmarks: one HTTP
// request per connection (the server closes after each), and an event-stream
// reader. Talks only to 127.0.0.1; every read is bounded by poll().

#include <arpa/inet.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

#include "web/sse.h"

namespace hilstand::web::testing {

using Clock = std::chrono::steady_clock;

class Connection {
 public:
  // To 127.0.0.1:port; receive_buffer_bytes > 0 sets SO_RCVBUF first (a small one makes a stuck client stuck sooner).
  explicit Connection(unsigned short port, int receive_buffer_bytes = 0) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    if (fd_ < 0) throw std::runtime_error("socket: " + std::string(std::strerror(errno)));
    if (receive_buffer_bytes > 0) ::setsockopt(fd_, SOL_SOCKET, SO_RCVBUF, &receive_buffer_bytes, sizeof receive_buffer_bytes);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
      const std::string why = std::strerror(errno);
      ::close(fd_);
      throw std::runtime_error("connect to 127.0.0.1:" + std::to_string(port) + ": " + why);
    }
  }
  ~Connection() {
    if (fd_ >= 0) ::close(fd_);
  }
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  void send(const std::string& bytes) {
    std::size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t n = ::send(fd_, bytes.data() + done, bytes.size() - done, MSG_NOSIGNAL);
      if (n <= 0) throw std::runtime_error("send: " + std::string(std::strerror(errno)));
      done += static_cast<std::size_t>(n);
    }
  }
  // Appends what arrives within `timeout` (one read); false when the peer
  // closed (or reset) the connection.
  bool read_some(std::string& out, std::chrono::milliseconds timeout) {
    pollfd p{fd_, POLLIN, 0};
    const int r = ::poll(&p, 1, static_cast<int>(timeout.count()));
    if (r <= 0) return true;  // nothing yet
    char buf[65536];
    const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
    if (n <= 0) return false;
    out.append(buf, static_cast<std::size_t>(n));
    return true;
  }
  int fd() const { return fd_; }

 private:
  int fd_ = -1;
};

struct Reply {
  int status = 0;
  std::string head;  // status line and headers
  std::string body;
};

inline Reply parse_reply(const std::string& raw) {
  Reply r;
  const auto end = raw.find("\r\n\r\n");
  r.head = raw.substr(0, end);
  if (end != std::string::npos) r.body = raw.substr(end + 4);
  if (raw.rfind("HTTP/1.1 ", 0) == 0) r.status = std::stoi(raw.substr(9, 3));
  return r;
}

// One request; the reply read until the server closes (every reply is Connection: close).
inline Reply request(unsigned short port, const std::string& method, const std::string& target,
                     const std::string& headers = "", const std::string& body = "",
                     std::chrono::milliseconds timeout = std::chrono::seconds(10)) {
  Connection c(port);
  std::string req = method + " " + target + " HTTP/1.1\r\n";
  if (headers.find("Host:") == std::string::npos) req += "Host: 127.0.0.1:" + std::to_string(port) + "\r\n";
  req += headers;
  if (!body.empty() || method == "POST") req += "Content-Length: " + std::to_string(body.size()) + "\r\n";
  req += "\r\n" + body;
  c.send(req);
  std::string raw;
  const auto deadline = Clock::now() + timeout;
  while (Clock::now() < deadline && c.read_some(raw, std::chrono::milliseconds(50))) {
  }
  return parse_reply(raw);
}

// An event stream: the response head, then the events as they come.
class EventStream {
 public:
  EventStream(unsigned short port, const std::string& target, int receive_buffer_bytes = 0)
      : c_(port, receive_buffer_bytes) {
    c_.send("GET " + target + " HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(port) +
            "\r\nAccept: text/event-stream\r\n\r\n");
  }
  // Reads until pred(events) holds; false on timeout or when the server closed first.
  template <class Pred>
  bool wait(Pred pred, std::chrono::milliseconds timeout) {
    const auto deadline = Clock::now() + timeout;
    while (!pred(events)) {
      if (Clock::now() > deadline || !open_) return pred(events);
      read(std::chrono::milliseconds(20));
    }
    return true;
  }
  // One bounded read; the events it completed are appended to `events`.
  void read(std::chrono::milliseconds timeout) {
    std::string bytes;
    open_ = c_.read_some(bytes, timeout) && open_;
    if (bytes.empty()) return;
    if (!head_done_) {
      head_ += bytes;
      const auto end = head_.find("\r\n\r\n");
      if (end == std::string::npos) return;
      bytes = head_.substr(end + 4);
      head_.resize(end);
      head_done_ = true;
    }
    for (auto& e : parser_.feed(bytes)) events.push_back(std::move(e));
  }
  bool open() const { return open_; }
  const std::string& head() const { return head_; }
  int status() const { return head_.rfind("HTTP/1.1 ", 0) == 0 ? std::stoi(head_.substr(9, 3)) : 0; }

  std::vector<SseEvent> events;

 private:
  Connection c_;
  std::string head_;
  bool head_done_ = false;
  bool open_ = true;
  SseParser parser_;
};

}  // namespace hilstand::web::testing
