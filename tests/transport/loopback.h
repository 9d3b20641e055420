#pragma once
// Test peers that stand where hardware would be: a pseudo-terminal whose master
// side the test drives, and a TCP listener on 127.0.0.1. Both hand the test a
// file descriptor wrapped in FdPeer (poll-bounded reads, full writes).

#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <stdlib.h>
#include <sys/socket.h>
#include <termios.h>
#include <unistd.h>

#include <arpa/inet.h>

#include <chrono>
#include <cstdint>
#include <stdexcept>
#include <string>

namespace hilstand::testing {

class FdPeer {
 public:
  explicit FdPeer(int fd = -1) : fd_(fd) {}
  ~FdPeer() { reset(); }
  FdPeer(FdPeer&& o) noexcept : fd_(o.fd_) { o.fd_ = -1; }
  FdPeer& operator=(FdPeer&& o) noexcept {
    if (this != &o) {
      reset();
      fd_ = o.fd_;
      o.fd_ = -1;
    }
    return *this;
  }
  FdPeer(const FdPeer&) = delete;
  FdPeer& operator=(const FdPeer&) = delete;

  int fd() const { return fd_; }
  bool valid() const { return fd_ >= 0; }
  void reset() {
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }

  // Appends what arrives within timeout to out. Returns false on end of
  // stream or error (for a pty master: the slave side hung up).
  bool read_some(std::string& out, std::chrono::milliseconds timeout) {
    pollfd p{fd_, POLLIN, 0};
    const int r = ::poll(&p, 1, static_cast<int>(timeout.count()));
    if (r <= 0) return r == 0;  // timeout: still alive
    char buf[4096];
    const ssize_t n = ::read(fd_, buf, sizeof buf);
    if (n <= 0) return false;
    out.append(buf, static_cast<std::size_t>(n));
    return true;
  }

  bool write_all(const std::string& bytes) {
    std::size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t n = ::write(fd_, bytes.data() + done, bytes.size() - done);
      if (n <= 0) return false;
      done += static_cast<std::size_t>(n);
    }
    return true;
  }

 private:
  int fd_;
};

// A pseudo-terminal. The test plays the device on master(); the code under
// test opens slave_path() as a serial port. The slave side is held open and
// set raw here, so that the master never sees a hang-up while the code under
// test reconnects and no byte is echoed back before it sets raw mode itself.
class PtyPair {
 public:
  PtyPair() {
    const int m = ::posix_openpt(O_RDWR | O_NOCTTY);
    if (m < 0 || ::grantpt(m) != 0 || ::unlockpt(m) != 0) throw std::runtime_error("posix_openpt failed");
    master_ = FdPeer(m);
    const char* name = ::ptsname(m);
    if (name == nullptr) throw std::runtime_error("ptsname failed");
    slave_path_ = name;
    const int s = ::open(name, O_RDWR | O_NOCTTY);
    if (s < 0) throw std::runtime_error("cannot open pty slave " + slave_path_);
    termios t{};
    ::tcgetattr(s, &t);
    ::cfmakeraw(&t);
    ::tcsetattr(s, TCSANOW, &t);
    held_slave_ = FdPeer(s);
  }
  FdPeer& master() { return master_; }
  const std::string& slave_path() const { return slave_path_; }
  std::string uri(const std::string& query = "") const {
    return "serial://" + slave_path_ + (query.empty() ? "" : "?" + query);
  }

 private:
  FdPeer master_;
  FdPeer held_slave_;
  std::string slave_path_;
};

// A listening TCP socket on 127.0.0.1 with a port chosen by the kernel.
class TcpListener {
 public:
  TcpListener() {
    const int s = ::socket(AF_INET, SOCK_STREAM, 0);
    if (s < 0) throw std::runtime_error("socket failed");
    listener_ = FdPeer(s);
    const int one = 1;
    ::setsockopt(s, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    a.sin_port = 0;
    if (::bind(s, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 || ::listen(s, 4) != 0) {
      throw std::runtime_error("bind/listen on 127.0.0.1 failed");
    }
    socklen_t len = sizeof a;
    ::getsockname(s, reinterpret_cast<sockaddr*>(&a), &len);
    port_ = ntohs(a.sin_port);
  }
  std::uint16_t port() const { return port_; }
  std::string uri() const { return "tcp://127.0.0.1:" + std::to_string(port_); }

  // An accepted connection, or an invalid peer after timeout.
  FdPeer accept(std::chrono::milliseconds timeout) {
    pollfd p{listener_.fd(), POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(timeout.count())) <= 0) return FdPeer();
    const int c = ::accept(listener_.fd(), nullptr, nullptr);
    if (c >= 0) {
      const int one = 1;
      ::setsockopt(c, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    }
    return FdPeer(c);
  }
  void close() { listener_.reset(); }

 private:
  FdPeer listener_;
  std::uint16_t port_ = 0;
};

}  // namespace hilstand::testing
