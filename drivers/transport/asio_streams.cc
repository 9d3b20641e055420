// TCP and serial ByteStreams on Boost.Asio. Each stream owns its io_context and
// runs it only inside a call, bounded by run_for (the pattern of Asio's
// blocking_tcp_client example): when the deadline passes, the handle is closed,
// which cancels the pending operation, and the context is run once more to
// collect the cancelled handler.

#include <sys/socket.h>

#include <array>
#include <cerrno>
#include <utility>  // before Asio: Boost 1.74 awaitable.hpp uses std::exchange without it

#include <boost/asio.hpp>
#include <fmt/format.h>

#include "transport/byte_stream.h"

namespace hilstand::transport {
namespace {

namespace asio = boost::asio;
using boost::system::error_code;

bool is_hangup(const error_code& ec) {
  return ec == asio::error::eof || ec == asio::error::connection_reset || ec == asio::error::broken_pipe ||
         ec == asio::error::connection_aborted ||
         ec == error_code(EIO, boost::system::system_category());  // pseudo-terminal peer gone
}

template <class Handle>
class AsioStream : public ByteStream {
 public:
  explicit AsioStream(std::string uri) : uri_(std::move(uri)), handle_(io_) {}
  ~AsioStream() override { close(); }

  IoResult write(std::string_view bytes, Timeout timeout) override {
    if (!is_open()) return not_open("write");
    error_code ec = asio::error::would_block;
    std::size_t n = 0;
    asio::async_write(handle_, asio::buffer(bytes.data(), bytes.size()), [&](const error_code& e, std::size_t k) {
      ec = e;
      n = k;
    });
    return finish(ec, n, timeout, "write");
  }

  IoResult read_some(std::string& out, Timeout timeout) override {
    if (!is_open()) return not_open("read");
    error_code ec = asio::error::would_block;
    std::size_t n = 0;
    handle_.async_read_some(asio::buffer(buffer_), [&](const error_code& e, std::size_t k) {
      ec = e;
      n = k;
    });
    IoResult r = finish(ec, n, timeout, "read");
    out.append(buffer_.data(), n);  // bytes that arrived before an error still count
    return r;
  }

  void close() override {
    error_code ignored;
    if (handle_.is_open()) handle_.close(ignored);
  }
  bool is_open() const override { return handle_.is_open(); }
  const std::string& uri() const override { return uri_; }

 protected:
  IoResult not_open(const char* what) const {
    return {IoStatus::kNotOpen, 0, fmt::format("{}: {} on a link that is not open (connect first)", uri_, what)};
  }

  // Runs the operation already started until it completes or timeout passes.
  IoResult finish(error_code& ec, std::size_t& n, Timeout timeout, const char* what) {
    io_.restart();
    io_.run_for(timeout);
    if (ec == asio::error::would_block) {
      close();    // cancels the operation
      io_.restart();
      io_.run();  // collects the cancelled handler
      return {IoStatus::kTimeout, n,
              fmt::format("{}: {} timed out after {} ms; link closed", uri_, what, timeout.count())};
    }
    if (ec) {
      close();
      const IoStatus status = is_hangup(ec) ? IoStatus::kClosed : IoStatus::kError;
      return {status, n, fmt::format("{}: {} failed: {}; link closed", uri_, what, ec.message())};
    }
    return {IoStatus::kOk, n, {}};
  }

  std::string uri_;
  asio::io_context io_;
  Handle handle_;
  std::array<char, 4096> buffer_{};
};

class TcpStream final : public AsioStream<asio::ip::tcp::socket> {
 public:
  TcpStream(std::string uri, TcpAddress address)
      : AsioStream(std::move(uri)), address_(std::move(address)), resolver_(io_) {}

  IoResult connect(Timeout timeout) override {
    if (is_open()) return {};
    error_code ec = asio::error::would_block;
    std::size_t unused = 0;
    resolver_.async_resolve(address_.host, std::to_string(address_.port),
                            [&](const error_code& e, const asio::ip::tcp::resolver::results_type& results) {
                              if (e) {
                                ec = e;
                                return;
                              }
                              asio::async_connect(handle_, results,
                                                  [&](const error_code& e2, const asio::ip::tcp::endpoint&) { ec = e2; });
                            });
    io_.restart();
    io_.run_for(timeout);
    if (ec == asio::error::would_block) {
      resolver_.cancel();
      close();
      io_.restart();
      io_.run();
      return {IoStatus::kTimeout, 0, fmt::format("{}: connect timed out after {} ms", uri_, timeout.count())};
    }
    if (ec) {
      close();
      return {IoStatus::kError, unused,
              fmt::format("{}: connect failed: {} (is the device or simulator listening?)", uri_, ec.message())};
    }
    error_code ignored;
    handle_.set_option(asio::ip::tcp::no_delay(true), ignored);  // small request/reply messages
    return {};
  }

  bool peer_closed() override {
    if (!is_open()) return false;
    char c = 0;
    // A peek that returns 0 bytes at once is the peer's FIN with nothing before it.
    const ssize_t n = ::recv(handle_.native_handle(), &c, 1, MSG_PEEK | MSG_DONTWAIT);
    return n == 0 || (n < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR);
  }

 private:
  TcpAddress address_;
  asio::ip::tcp::resolver resolver_;
};

class SerialStream final : public AsioStream<asio::serial_port> {
 public:
  SerialStream(std::string uri, SerialSettings settings) : AsioStream(std::move(uri)), settings_(std::move(settings)) {}

  // Opening a tty is not a blocking operation (Asio opens with O_NONBLOCK), so
  // the timeout is not needed here; the settings are applied at once.
  IoResult connect(Timeout /*timeout*/) override {
    if (is_open()) return {};
    error_code ec;
    handle_.open(settings_.device, ec);
    if (ec) {
      return {IoStatus::kError, 0,
              fmt::format("{}: cannot open {}: {} (does the device exist, and may this user open it?)", uri_,
                          settings_.device, ec.message())};
    }
    using B = asio::serial_port_base;
    const B::parity::type parity = settings_.parity == Parity::kOdd    ? B::parity::odd
                                   : settings_.parity == Parity::kEven ? B::parity::even
                                                                       : B::parity::none;
    const B::stop_bits::type stop = settings_.stop_bits == StopBits::kTwo            ? B::stop_bits::two
                                    : settings_.stop_bits == StopBits::kOnePointFive ? B::stop_bits::onepointfive
                                                                                     : B::stop_bits::one;
    const B::flow_control::type flow = settings_.flow == FlowControl::kHardware   ? B::flow_control::hardware
                                       : settings_.flow == FlowControl::kSoftware ? B::flow_control::software
                                                                                  : B::flow_control::none;
    const char* failed = nullptr;
    if (handle_.set_option(B::baud_rate(settings_.baud), ec)) failed = "baud rate";
    else if (handle_.set_option(B::character_size(settings_.character_size), ec)) failed = "character size";
    else if (handle_.set_option(B::parity(parity), ec)) failed = "parity";
    else if (handle_.set_option(B::stop_bits(stop), ec)) failed = "stop bits";
    else if (handle_.set_option(B::flow_control(flow), ec)) failed = "flow control";
    if (failed) {
      close();
      return {IoStatus::kError, 0, fmt::format("{}: cannot set {}: {}", uri_, failed, ec.message())};
    }
    return {};
  }

 private:
  SerialSettings settings_;
};

}  // namespace

std::unique_ptr<ByteStream> make_stream(const LinkUri& uri) {
  if (uri.kind == LinkUri::Kind::kTcp) return std::make_unique<TcpStream>(uri.text, uri.tcp);
  return std::make_unique<SerialStream>(uri.text, uri.serial);
}

}  // namespace hilstand::transport
