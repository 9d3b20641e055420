// The simulated stand's server (server.h): sockets, pseudo-terminals, timers
// and the link faults, on one Asio thread, around the rig and its services.

#include "sim/server.h"

#include <unistd.h>

#include <utility>  // before Asio: Boost 1.74 awaitable.hpp uses std::exchange without it

#include <boost/asio.hpp>
#include <fmt/format.h>

#include <array>
#include <chrono>
#include <deque>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "common/unique_fd.h"
#include "macnet/codec.h"
#include "sim/eload_service.h"
#include "sim/macnet_service.h"
#include "sim/relay_service.h"
#include "sim/rig.h"
#include "transport/pty.h"

namespace hilstand::sim {

namespace asio = boost::asio;
using asio::ip::tcp;

namespace {

constexpr auto kTick = std::chrono::milliseconds(20);  // real-time physics and fault polling
// Real time: each read of requests moves the rig clock to the wall clock, but
// steps the physics (every channel) only when it is at least this far behind,
// so that thousands of requests a second do not each step hundreds of channels.
// Readings are then at most this old; commands still carry the exact time.
constexpr double kMinRealTimeStepS = 0.005;
// The physics is late when the server caught it up more than two ticks behind
// the wall clock: it was too busy to keep the rig's time.
constexpr double kLateLagS = 2 * std::chrono::duration<double>(kTick).count();
// What a garbage fault writes: bytes no JSON parser takes, then a line end, so
// a client sees one bad frame and can resynchronise on the next reply.
constexpr std::string_view kGarbage = "\x01\xfe}{garbage\"\xff\r\n";

std::string tcp_uri(const tcp::endpoint& ep) {
  return fmt::format("tcp://{}:{}", ep.address().to_string(), ep.port());
}

using transport::open_pty;
using transport::Pty;

class ServerImpl;

// One link to the cycler (a TCP connection or the pseudo-terminal): frames
// requests by brace matching, answers through the service, and applies the
// link faults (stall, delay, garbage) on the way out.
class CyclerLink : public std::enable_shared_from_this<CyclerLink> {
 public:
  template <class Stream>
  CyclerLink(ServerImpl& sim, Stream stream, bool is_pty);
  void start() { read(); }
  void drop();  // close (TCP) or lose everything in flight (pseudo-terminal)
  void close();  // for good: the server is stopping
  bool is_pty() const { return is_pty_; }

 private:
  void read();
  void on_bytes(std::string_view bytes);
  void answer_frames();  // the complete frames the framer holds
  void send(std::string bytes);
  void write_next();

  ServerImpl& sim_;
  bool is_pty_;
  std::unique_ptr<asio::ip::tcp::socket> socket_;
  std::unique_ptr<asio::posix::stream_descriptor> pty_;
  macnet::RequestFramer framer_;
  // Large enough for a pipelining client's whole tick in one read (256
  // channels' (6,8), (4,7) and (4,4) are about 75 KB).
  std::vector<char> buffer_ = std::vector<char>(256 * 1024);
  std::deque<std::string> outbox_;  // replies not yet handed to the socket
  std::string inflight_;            // what the write under way is writing: every reply queued when it began
  bool writing_ = false;
  bool in_batch_ = false;  // answering the frames of one read: write once, after the last
  bool closed_ = false;
  std::uint64_t generation_ = 0;  // bumps on drop, so delayed replies from before it are lost
};

class ServerImpl {
 public:
  ServerImpl(const RigConfig& rig, bool virtual_time, std::string maccor_dir = {})
      : rig_(rig),
        service_(rig_, {virtual_time,
                        virtual_time ? std::chrono::system_clock::time_point(std::chrono::seconds(1767225600))  // 2026-01-01
                                     : std::chrono::system_clock::now(),
                        std::move(maccor_dir)}),
        relays_(rig_),
        virtual_time_(virtual_time),
        tick_(io_),
        start_(WallClock::now()) {}
  ~ServerImpl() { close_all(); }
  ServerImpl(const ServerImpl&) = delete;
  ServerImpl& operator=(const ServerImpl&) = delete;

  asio::io_context& io() { return io_; }
  bool virtual_time() const { return virtual_time_; }
  SimRig& rig() { return rig_; }
  const ServerAddresses& addresses() const { return addresses_; }

  // Brings the rig to the wall clock (real time) and acts on drop faults.
  // move_clock false leaves the rig clock where it is: the requests of one read
  // all carry the time they were read, however long answering them takes, so
  // a client's set points 100 ms apart stay 100 ms apart (the throttle) when
  // hundreds of requests share a read.
  void sync(bool move_clock = true) {
    const auto now = WallClock::now();
    if (!virtual_time_ && move_clock) {
      const double t_s = std::chrono::duration<double>(now - start_).count();
      rig_.set_clock(t_s);
      const double lag_s = t_s - rig_.time_s();
      if (lag_s >= kMinRealTimeStepS) {
        rig_.record_lag(lag_s, kLateLagS);
        rig_.advance_to(t_s, now);
      }
    }
    rig_.faults().update(rig_.clock_s(), now);
    // A drop with a duration takes the cycler off the network: connects are
    // refused until it is over, then it listens on the same port again.
    const bool refuse = rig_.faults().link(FaultTarget::kCycler, now).refuse;
    if (refuse && cycler_acceptor_) {
      boost::system::error_code ec;
      cycler_acceptor_->close(ec);
      cycler_acceptor_.reset();
    } else if (!refuse && !cycler_acceptor_ && cycler_endpoint_.port() != 0 && !closed_) {
      cycler_acceptor_ = std::make_shared<tcp::acceptor>(io_, cycler_endpoint_);
      accept_cycler(cycler_acceptor_);
    }
    // After the acceptor is closed: a client woken by the drop must find the port shut.
    if (rig_.faults().take_drop(FaultTarget::kCycler)) {
      for (auto& weak : cycler_links_) {
        if (auto l = weak.lock()) l->drop();
      }
    }
    if (rig_.faults().take_drop(FaultTarget::kRelay)) {
      for (auto& s : relay_sockets_) {
        if (auto sock = s.lock()) {
          boost::system::error_code ec;
          sock->close(ec);
        }
      }
    }
  }

  std::string handle(std::string_view frame) {
    sync(false);
    const auto parsed = macnet::parse_request(frame);
    std::string reply;
    if (!parsed.ok()) {
      reply = macnet::encode_error(parsed.id, parsed.error);
    } else {
      reply = macnet::encode_reply(service_.handle(*parsed.value, WallClock::now()));
    }
    sync(false);  // an Advance_s may have reached a fault's time
    return reply;
  }

  void add_cycler_link(const std::shared_ptr<CyclerLink>& link) {
    std::erase_if(cycler_links_, [](const auto& w) { return w.expired(); });
    cycler_links_.push_back(link);
    link->start();
  }

  void listen_cycler(const Endpoint& at) {
    auto acceptor = std::make_shared<tcp::acceptor>(io_, tcp::endpoint(asio::ip::make_address(at.host), at.port));
    cycler_endpoint_ = acceptor->local_endpoint();
    addresses_.cycler.push_back(tcp_uri(cycler_endpoint_));
    cycler_acceptor_ = acceptor;
    accept_cycler(acceptor);
  }

  void serve_cycler_pty() {
    Pty p = open_pty();
    keepalive_fds_.push_back(std::move(p.slave_keepalive));
    addresses_.cycler.push_back("serial://" + p.path);
    add_cycler_link(std::make_shared<CyclerLink>(*this, asio::posix::stream_descriptor(io_, p.master.release()), true));
  }

  void listen_relay(const Endpoint& at) {
    relay_acceptor_ = std::make_shared<tcp::acceptor>(io_, tcp::endpoint(asio::ip::make_address(at.host), at.port));
    addresses_.relay.push_back(tcp_uri(relay_acceptor_->local_endpoint()));
    accept_relay(relay_acceptor_);
  }

  void serve_relay_pty() {
    Pty p = open_pty();
    keepalive_fds_.push_back(std::move(p.slave_keepalive));
    addresses_.relay.push_back("serial://" + p.path);
    relay_pty_ = std::make_shared<asio::posix::stream_descriptor>(io_, p.master.release());
    read_relay(relay_pty_, std::make_shared<std::array<char, 256>>());
  }

  void listen_eloads(const Endpoint& at) {
    std::uint16_t next_port = at.port;
    for (std::size_t c = 0; c < rig_.channel_count(); ++c) {
      if (!rig_.eload(c)) continue;
      auto acceptor = std::make_shared<tcp::acceptor>(io_, tcp::endpoint(asio::ip::make_address(at.host), next_port));
      if (next_port != 0) ++next_port;
      addresses_.eload.push_back({static_cast<int>(c) + 1, tcp_uri(acceptor->local_endpoint())});
      eload_acceptors_.push_back(acceptor);
      accept_eload(acceptor, c);
    }
  }

  void stop_on(const std::vector<int>& signals) {
    if (signals.empty()) return;
    signals_.emplace(io_);
    for (int s : signals) signals_->add(s);
    signals_->async_wait([this](boost::system::error_code ec, int) {
      if (!ec) io_.stop();
    });
  }

  void run() {
    start_ = WallClock::now();
    tick();
    try {
      io_.run();
    } catch (...) {
      close_all();
      throw;
    }
    close_all();
  }

  void stop() { io_.stop(); }  // thread-safe; a stop before run() makes run() return at once

  // Closes every listener, link, pseudo-terminal and timer. On the thread that
  // ran the io_context (after it returned) or in the destructor: never
  // concurrently with a handler.
  void close_all() {
    closed_ = true;
    boost::system::error_code ec;
    if (cycler_acceptor_) cycler_acceptor_->close(ec);
    cycler_acceptor_.reset();
    if (relay_acceptor_) relay_acceptor_->close(ec);
    relay_acceptor_.reset();
    for (auto& weak : cycler_links_) {
      if (auto l = weak.lock()) l->close();
    }
    for (auto& s : relay_sockets_) {
      if (auto sock = s.lock()) sock->close(ec);
    }
    if (relay_pty_) relay_pty_->close(ec);
    relay_pty_.reset();
    for (auto& a : eload_acceptors_) a->close(ec);
    eload_acceptors_.clear();
    for (auto& s : eload_sockets_) {
      if (auto sock = s.lock()) sock->close(ec);
    }
    tick_.cancel();
    if (signals_) signals_->cancel(ec);
    keepalive_fds_.clear();
  }

 private:
  void accept_cycler(std::shared_ptr<tcp::acceptor> acceptor) {
    acceptor->async_accept([this, acceptor](boost::system::error_code ec, tcp::socket socket) {
      if (ec) return;  // closed by a drop fault, or shutting down
      socket.set_option(tcp::no_delay(true), ec);
      add_cycler_link(std::make_shared<CyclerLink>(*this, std::move(socket), false));
      accept_cycler(acceptor);
    });
  }

  void accept_relay(std::shared_ptr<tcp::acceptor> acceptor) {
    acceptor->async_accept([this, acceptor](boost::system::error_code ec, tcp::socket socket) {
      if (ec) return;
      sync();
      if (rig_.faults().link(FaultTarget::kRelay, WallClock::now()).refuse) {
        socket.close(ec);
      } else {
        auto s = std::make_shared<tcp::socket>(std::move(socket));
        std::erase_if(relay_sockets_, [](const auto& w) { return w.expired(); });
        relay_sockets_.push_back(s);
        read_relay(s, std::make_shared<std::array<char, 256>>());
      }
      accept_relay(acceptor);
    });
  }

  // One SCPI host connection: its own line framer, replies written in order.
  struct EloadLink {
    EloadLink(tcp::socket s, SimRig& rig, std::size_t channel) : socket(std::move(s)), service(rig, channel) {}
    tcp::socket socket;
    EloadService service;
    std::array<char, 512> buffer{};
    std::deque<std::string> outbox;
    bool writing = false;
  };

  void accept_eload(std::shared_ptr<tcp::acceptor> acceptor, std::size_t channel) {
    acceptor->async_accept([this, acceptor, channel](boost::system::error_code ec, tcp::socket socket) {
      if (ec) return;
      socket.set_option(tcp::no_delay(true), ec);
      auto link = std::make_shared<EloadLink>(std::move(socket), rig_, channel);
      std::erase_if(eload_sockets_, [](const auto& w) { return w.expired(); });
      eload_sockets_.push_back(std::shared_ptr<tcp::socket>(link, &link->socket));
      read_eload(link);
      accept_eload(acceptor, channel);
    });
  }

  void read_eload(std::shared_ptr<EloadLink> link) {
    link->socket.async_read_some(asio::buffer(link->buffer), [this, link](boost::system::error_code ec, std::size_t n) {
      if (ec) return;
      sync();
      std::string reply = link->service.feed(std::string_view(link->buffer.data(), n), WallClock::now());
      if (!reply.empty()) {
        link->outbox.push_back(std::move(reply));
        if (!link->writing) write_eload(link);
      }
      read_eload(link);
    });
  }

  void write_eload(std::shared_ptr<EloadLink> link) {
    if (link->outbox.empty()) {
      link->writing = false;
      return;
    }
    link->writing = true;
    asio::async_write(link->socket, asio::buffer(link->outbox.front()),
                      [this, link](boost::system::error_code ec, std::size_t) {
                        link->outbox.pop_front();
                        if (ec) {
                          link->writing = false;
                          return;
                        }
                        write_eload(link);
                      });
  }

  template <class Stream>
  void read_relay(std::shared_ptr<Stream> stream, std::shared_ptr<std::array<char, 256>> buf) {
    stream->async_read_some(asio::buffer(*buf), [this, stream, buf](boost::system::error_code ec, std::size_t n) {
      if (ec) return;
      sync();
      if (!rig_.faults().link(FaultTarget::kRelay, WallClock::now()).stall) {
        relays_.feed(std::string_view(buf->data(), n));  // a stalled board ignores what it is sent
      }
      read_relay(stream, buf);
    });
  }

  void tick() {
    sync();
    tick_.expires_after(kTick);
    tick_.async_wait([this](boost::system::error_code ec) {
      if (!ec) tick();
    });
  }

  asio::io_context io_;  // first: destroyed last, after everything that uses it
  SimRig rig_;
  MacNetService service_;
  RelayService relays_;
  ServerAddresses addresses_;
  bool virtual_time_;
  asio::steady_timer tick_;
  WallClock::time_point start_;
  std::vector<std::weak_ptr<CyclerLink>> cycler_links_;
  std::shared_ptr<tcp::acceptor> cycler_acceptor_;
  tcp::endpoint cycler_endpoint_;
  std::shared_ptr<tcp::acceptor> relay_acceptor_;
  std::vector<std::weak_ptr<tcp::socket>> relay_sockets_;
  std::shared_ptr<asio::posix::stream_descriptor> relay_pty_;
  std::vector<std::shared_ptr<tcp::acceptor>> eload_acceptors_;
  std::vector<std::weak_ptr<tcp::socket>> eload_sockets_;
  std::optional<asio::signal_set> signals_;
  std::vector<UniqueFd> keepalive_fds_;  // closed with the server
  bool closed_ = false;  // close_all() ran: a drop fault's end must not listen again
};

template <class Stream>
CyclerLink::CyclerLink(ServerImpl& sim, Stream stream, bool is_pty) : sim_(sim), is_pty_(is_pty) {
  if constexpr (std::is_same_v<Stream, tcp::socket>) {
    socket_ = std::make_unique<tcp::socket>(std::move(stream));
  } else {
    pty_ = std::make_unique<asio::posix::stream_descriptor>(std::move(stream));
  }
}

void CyclerLink::read() {
  auto self = shared_from_this();
  auto handler = [this, self](boost::system::error_code ec, std::size_t n) {
    if (ec) {
      // A pseudo-terminal reports EIO while no client has it open: wait and retry.
      if (is_pty_ && !closed_) {
        auto t = std::make_shared<asio::steady_timer>(sim_.io(), std::chrono::milliseconds(10));
        t->async_wait([this, self, t](boost::system::error_code) { read(); });
      }
      closed_ = closed_ || !is_pty_;
      return;
    }
    // The rest of a pipelined tick may be arriving as the first bytes wake us:
    // take what is there now, so that it shares this read's time.
    while (socket_ && n < buffer_.size()) {
      boost::system::error_code more_ec;
      if (socket_->available(more_ec) == 0 || more_ec) break;
      const std::size_t more = socket_->read_some(asio::buffer(buffer_.data() + n, buffer_.size() - n), more_ec);
      if (more_ec) break;  // the next asynchronous read reports it
      n += more;
    }
    on_bytes(std::string_view(buffer_.data(), n));
    if (!closed_) read();
  };
  if (socket_) {
    socket_->async_read_some(asio::buffer(buffer_), handler);
  } else {
    pty_->async_read_some(asio::buffer(buffer_), handler);
  }
}

void CyclerLink::on_bytes(std::string_view bytes) {
  sim_.sync();  // the time of every request in this read
  // Many requests arrive in one read from a pipelining client; their replies
  // go out in one write rather than a system call each.
  in_batch_ = true;
  struct EndBatch {
    CyclerLink& link;
    ~EndBatch() {
      link.in_batch_ = false;
      if (!link.writing_ && !link.closed_) link.write_next();
    }
  } end_batch{*this};
  // Fed a piece at a time: the framer moves its buffer down after each frame,
  // so a small buffer keeps that cheap.
  constexpr std::size_t kPiece = 4096;
  while (bytes.size() > kPiece) {
    framer_.feed(bytes.substr(0, kPiece));
    bytes.remove_prefix(kPiece);
    answer_frames();
    if (closed_) return;
  }
  framer_.feed(bytes);
  answer_frames();
}

void CyclerLink::answer_frames() {
  for (auto f = framer_.next(); f.status != macnet::FrameStatus::kNeedMore; f = framer_.next()) {
    sim_.sync(false);
    if (closed_) return;
    // A stalled cycler reads requests and neither acts on them nor answers. The
    // link faults are those at the request's arrival, so the command that
    // injects a delay is itself answered at once.
    const auto faults = sim_.rig().faults().link(FaultTarget::kCycler, WallClock::now());
    if (faults.stall) continue;
    std::string reply;
    if (f.status == macnet::FrameStatus::kBad) {
      reply = macnet::encode_error(nullptr, {macnet::rpc_code::kParseError, f.error, {}});
    } else {
      reply = sim_.handle(f.text);
    }
    if (closed_) return;  // the request itself triggered a drop
    if (sim_.rig().faults().take_garbage(FaultTarget::kCycler, WallClock::now())) send(std::string(kGarbage));
    if (faults.delay.count() > 0) {
      // Each late reply keeps its own time, so a later prompt one can overtake it
      // (what makes a stale reply reach a client that gave up waiting).
      auto self = shared_from_this();
      auto t = std::make_shared<asio::steady_timer>(
          sim_.io(), std::chrono::duration_cast<WallClock::duration>(faults.delay));
      t->async_wait([this, self, t, reply = std::move(reply), gen = generation_](boost::system::error_code ec) mutable {
        if (!ec && gen == generation_) send(std::move(reply));
      });
    } else {
      send(std::move(reply));
    }
  }
}

void CyclerLink::send(std::string bytes) {
  if (closed_) return;
  outbox_.push_back(std::move(bytes));
  if (!writing_ && !in_batch_) write_next();
}

void CyclerLink::write_next() {
  if (outbox_.empty() || closed_) {
    writing_ = false;
    return;
  }
  writing_ = true;
  inflight_.clear();
  for (const auto& reply : outbox_) inflight_ += reply;
  outbox_.clear();
  auto self = shared_from_this();
  auto done = [this, self](boost::system::error_code ec, std::size_t) {
    if (ec && !is_pty_) {
      closed_ = true;
      writing_ = false;
      return;
    }
    write_next();
  };
  if (socket_) {
    asio::async_write(*socket_, asio::buffer(inflight_), done);
  } else {
    asio::async_write(*pty_, asio::buffer(inflight_), done);
  }
}

void CyclerLink::drop() {
  ++generation_;
  framer_ = macnet::RequestFramer();
  if (socket_) {
    closed_ = true;
    boost::system::error_code ec;
    socket_->shutdown(tcp::socket::shutdown_both, ec);
    socket_->close(ec);
    outbox_.clear();
  } else {
    // A pseudo-terminal cannot be unplugged: lose what is in flight instead.
    tcflush(pty_->native_handle(), TCIOFLUSH);
    outbox_.clear();  // what is being written stays valid in inflight_
  }
}

void CyclerLink::close() {
  closed_ = true;
  boost::system::error_code ec;
  if (socket_) {
    socket_->close(ec);
  } else {
    pty_->close(ec);
  }
}

}  // namespace

class SimServer::Impl : public ServerImpl {
 public:
  using ServerImpl::ServerImpl;
};

SimServer::SimServer(const RigConfig& rig, ServerOptions options)
    : impl_(std::make_unique<Impl>(rig, options.virtual_time, options.maccor_dir)) {
  impl_->listen_cycler(options.cycler);
  if (options.cycler_pty) impl_->serve_cycler_pty();
  if (options.relay_tcp) {
    impl_->listen_relay(options.relay_endpoint);
  } else {
    impl_->serve_relay_pty();
  }
  if (options.eload_tcp) impl_->listen_eloads(options.eload_endpoint);
  impl_->stop_on(options.stop_signals);
}

SimServer::~SimServer() = default;

const ServerAddresses& SimServer::addresses() const { return impl_->addresses(); }

void SimServer::run() { impl_->run(); }

void SimServer::stop() { impl_->stop(); }

}  // namespace hilstand::sim
