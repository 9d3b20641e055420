// build/bin/hilstand-sim: the simulated test stand. Serves the cycler (MacNet
// JSON-RPC over TCP, optionally also on a pseudo-terminal) and the relay board
// (on a pseudo-terminal, or TCP), with the rig's physics in drivers/sim. Thin:
// sockets, timers and fault injection on the links; the rig decides the rest.
//
// Prints each address it serves as its first lines of standard output
// ("cycler tcp://127.0.0.1:57570", "relay serial:///dev/pts/7"), then "ready".
// Exits 0 on SIGINT or SIGTERM, 2 on a bad rig file or argument.

#include <fcntl.h>
#include <signal.h>
#include <stdlib.h>
#include <sys/prctl.h>
#include <termios.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <boost/asio.hpp>
#include <fmt/format.h>

#include <chrono>
#include <cstdio>
#include <deque>
#include <functional>
#include <list>
#include <memory>
#include <optional>
#include <string>

#include "common/error.h"
#include "common/unique_fd.h"
#include "macnet/codec.h"
#include "sim/macnet_service.h"
#include "sim/relay_service.h"
#include "sim/rig.h"

namespace asio = boost::asio;
using asio::ip::tcp;
using hilstand::UniqueFd;
using hilstand::sim::FaultTarget;
using hilstand::sim::WallClock;

namespace {

constexpr auto kTick = std::chrono::milliseconds(20);  // real-time physics and fault polling
// What a garbage fault writes: bytes no JSON parser takes, then a line end, so
// a client sees one bad frame and can resynchronise on the next reply.
constexpr std::string_view kGarbage = "\x01\xfe}{garbage\"\xff\r\n";

struct HostPort {
  std::string host;
  unsigned short port = 0;
};

HostPort parse_host_port(const std::string& s, const char* option) {
  const auto colon = s.rfind(':');
  if (colon == std::string::npos || colon == 0) {
    throw hilstand::InputError(fmt::format("{} '{}': expected HOST:PORT, e.g. 127.0.0.1:57570", option, s));
  }
  HostPort hp{s.substr(0, colon), 0};
  try {
    const unsigned long port = std::stoul(s.substr(colon + 1));
    if (port > 65535) throw std::out_of_range("port");
    hp.port = static_cast<unsigned short>(port);
  } catch (const std::exception&) {
    throw hilstand::InputError(fmt::format("{} '{}': the port must be 0..65535 (0 picks a free one)", option, s));
  }
  return hp;
}

// A pseudo-terminal whose slave end a client opens like a serial port. The
// simulator keeps a slave descriptor open itself, so a client closing and
// reopening the device does not hang the master up.
struct Pty {
  UniqueFd master;
  UniqueFd slave_keepalive;
  std::string path;
};

Pty open_pty() {
  Pty p;
  p.master.reset(posix_openpt(O_RDWR | O_NOCTTY));
  if (!p.master || grantpt(p.master.get()) != 0 || unlockpt(p.master.get()) != 0) {
    throw std::runtime_error("cannot create a pseudo-terminal (posix_openpt)");
  }
  p.path = ptsname(p.master.get());
  p.slave_keepalive.reset(::open(p.path.c_str(), O_RDWR | O_NOCTTY));
  if (!p.slave_keepalive) throw std::runtime_error(fmt::format("cannot open {}", p.path));
  termios t{};
  tcgetattr(p.slave_keepalive.get(), &t);
  cfmakeraw(&t);  // bytes pass unchanged: no echo, no CR/LF translation
  tcsetattr(p.slave_keepalive.get(), TCSANOW, &t);
  return p;
}

class Simulator;

// One link to the cycler (a TCP connection or the pseudo-terminal): frames
// requests by brace matching, answers through the service, and applies the
// link faults (stall, delay, garbage) on the way out.
class CyclerLink : public std::enable_shared_from_this<CyclerLink> {
 public:
  template <class Stream>
  CyclerLink(Simulator& sim, Stream stream, bool is_pty);
  void start() { read(); }
  void drop();  // close (TCP) or lose everything in flight (pseudo-terminal)
  bool is_pty() const { return is_pty_; }

 private:
  void read();
  void on_bytes(std::string_view bytes);
  void send(std::string bytes);
  void write_next();

  Simulator& sim_;
  bool is_pty_;
  std::unique_ptr<asio::ip::tcp::socket> socket_;
  std::unique_ptr<asio::posix::stream_descriptor> pty_;
  hilstand::macnet::RequestFramer framer_;
  std::array<char, 4096> buffer_{};
  std::deque<std::string> outbox_;
  bool writing_ = false;
  bool closed_ = false;
  std::uint64_t generation_ = 0;  // bumps on drop, so delayed replies from before it are lost
};

class Simulator {
 public:
  Simulator(asio::io_context& io, const hilstand::sim::RigConfig& rig, bool virtual_time)
      : io_(io),
        rig_(rig),
        service_(rig_, {virtual_time, virtual_time ? std::chrono::system_clock::time_point(
                                                         std::chrono::seconds(1767225600))  // 2026-01-01
                                                   : std::chrono::system_clock::now()}),
        relays_(rig_),
        virtual_time_(virtual_time),
        tick_(io),
        start_(WallClock::now()) {}

  asio::io_context& io() { return io_; }
  bool virtual_time() const { return virtual_time_; }
  hilstand::sim::SimRig& rig() { return rig_; }

  // Brings the rig to the wall clock (real time) and acts on drop faults.
  void sync() {
    const auto now = WallClock::now();
    if (!virtual_time_) rig_.advance_to(std::chrono::duration<double>(now - start_).count(), now);
    rig_.faults().update(rig_.time_s(), now);
    // A drop with a duration takes the cycler off the network: connects are
    // refused until it is over, then it listens on the same port again.
    const bool refuse = rig_.faults().link(FaultTarget::kCycler, now).refuse;
    if (refuse && cycler_acceptor_) {
      boost::system::error_code ec;
      cycler_acceptor_->close(ec);
      cycler_acceptor_.reset();
    } else if (!refuse && !cycler_acceptor_ && cycler_endpoint_.port() != 0) {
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
    sync();
    const auto parsed = hilstand::macnet::parse_request(frame);
    std::string reply;
    if (!parsed.ok()) {
      reply = hilstand::macnet::encode_error(parsed.id, parsed.error);
    } else {
      reply = hilstand::macnet::encode_reply(service_.handle(*parsed.value, WallClock::now()));
    }
    sync();  // an Advance_s may have reached a fault's time
    return reply;
  }

  void add_cycler_link(const std::shared_ptr<CyclerLink>& link) {
    std::erase_if(cycler_links_, [](const auto& w) { return w.expired(); });
    cycler_links_.push_back(link);
    link->start();
  }

  void listen_cycler(const HostPort& hp) {
    auto acceptor = std::make_shared<tcp::acceptor>(io_, tcp::endpoint(asio::ip::make_address(hp.host), hp.port));
    cycler_endpoint_ = acceptor->local_endpoint();
    fmt::print("cycler tcp://{}:{}\n", cycler_endpoint_.address().to_string(), cycler_endpoint_.port());
    cycler_acceptor_ = acceptor;
    accept_cycler(acceptor);
  }

  void serve_cycler_pty() {
    Pty p = open_pty();
    keepalive_fds_.push_back(std::move(p.slave_keepalive));
    fmt::print("cycler serial://{}\n", p.path);
    add_cycler_link(std::make_shared<CyclerLink>(*this, asio::posix::stream_descriptor(io_, p.master.release()), true));
  }

  void listen_relay(const HostPort& hp) {
    auto acceptor = std::make_shared<tcp::acceptor>(io_, tcp::endpoint(asio::ip::make_address(hp.host), hp.port));
    const auto ep = acceptor->local_endpoint();
    fmt::print("relay tcp://{}:{}\n", ep.address().to_string(), ep.port());
    accept_relay(acceptor);
  }

  void serve_relay_pty() {
    Pty p = open_pty();
    keepalive_fds_.push_back(std::move(p.slave_keepalive));
    fmt::print("relay serial://{}\n", p.path);
    auto pty = std::make_shared<asio::posix::stream_descriptor>(io_, p.master.release());
    read_relay(pty, std::make_shared<std::array<char, 256>>());
  }

  void start_ticking() {
    start_ = WallClock::now();
    tick();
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

  asio::io_context& io_;
  hilstand::sim::SimRig rig_;
  hilstand::sim::MacNetService service_;
  hilstand::sim::RelayService relays_;
  bool virtual_time_;
  asio::steady_timer tick_;
  WallClock::time_point start_;
  std::vector<std::weak_ptr<CyclerLink>> cycler_links_;
  std::shared_ptr<tcp::acceptor> cycler_acceptor_;
  tcp::endpoint cycler_endpoint_;
  std::vector<std::weak_ptr<tcp::socket>> relay_sockets_;
  std::vector<UniqueFd> keepalive_fds_;  // closed with the simulator
};

template <class Stream>
CyclerLink::CyclerLink(Simulator& sim, Stream stream, bool is_pty) : sim_(sim), is_pty_(is_pty) {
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
  framer_.feed(bytes);
  for (auto f = framer_.next(); f.status != hilstand::macnet::FrameStatus::kNeedMore; f = framer_.next()) {
    sim_.sync();
    if (closed_) return;
    // A stalled cycler reads requests and neither acts on them nor answers. The
    // link faults are those at the request's arrival, so the command that
    // injects a delay is itself answered at once.
    const auto faults = sim_.rig().faults().link(FaultTarget::kCycler, WallClock::now());
    if (faults.stall) continue;
    std::string reply;
    if (f.status == hilstand::macnet::FrameStatus::kBad) {
      reply = hilstand::macnet::encode_error(nullptr, {hilstand::macnet::rpc_code::kParseError, f.error, {}});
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
  if (!writing_) write_next();
}

void CyclerLink::write_next() {
  if (outbox_.empty() || closed_) {
    writing_ = false;
    return;
  }
  writing_ = true;
  auto self = shared_from_this();
  auto done = [this, self](boost::system::error_code ec, std::size_t) {
    if (!outbox_.empty()) outbox_.pop_front();
    if (ec && !is_pty_) {
      closed_ = true;
      writing_ = false;
      return;
    }
    write_next();
  };
  if (socket_) {
    asio::async_write(*socket_, asio::buffer(outbox_.front()), done);
  } else {
    asio::async_write(*pty_, asio::buffer(outbox_.front()), done);
  }
}

void CyclerLink::drop() {
  ++generation_;
  framer_ = hilstand::macnet::RequestFramer();
  if (socket_) {
    closed_ = true;
    boost::system::error_code ec;
    socket_->shutdown(tcp::socket::shutdown_both, ec);
    socket_->close(ec);
    outbox_.clear();
  } else {
    // A pseudo-terminal cannot be unplugged: lose what is in flight instead.
    tcflush(pty_->native_handle(), TCIOFLUSH);
    if (!writing_) outbox_.clear();
  }
}

struct Args {
  std::string rig_path;
  std::string listen = "127.0.0.1:57570";
  std::string relay_listen;
  bool pty = false;
  bool virtual_time = false;
  std::optional<std::uint64_t> seed;
};

int run(const Args& a) {
  hilstand::sim::RigConfig rig = hilstand::sim::load_rig_file(a.rig_path);
  if (a.seed) rig.seed = *a.seed;
  asio::io_context io;
  Simulator sim(io, rig, a.virtual_time);
  sim.listen_cycler(parse_host_port(a.listen, "--listen"));
  if (a.pty) sim.serve_cycler_pty();
  if (!a.relay_listen.empty()) {
    sim.listen_relay(parse_host_port(a.relay_listen, "--relay-listen"));
  } else {
    sim.serve_relay_pty();
  }
  asio::signal_set signals(io, SIGINT, SIGTERM);
  signals.async_wait([&io](boost::system::error_code, int) { io.stop(); });
  sim.start_ticking();
  fmt::print("ready\n");
  std::fflush(stdout);
  io.run();
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"hilstand-sim: a simulated battery test stand (MacNet cycler and relay board)"};
  Args a;
  std::uint64_t seed = 0;
  app.add_option("--rig", a.rig_path, "Rig file (TOML), e.g. profiles/rigs/edge540-stand.toml")
      ->required()
      ->check(CLI::ExistingFile);
  app.add_option("--listen", a.listen, "Cycler MacNet JSON on HOST:PORT (port 0 picks a free one)")
      ->capture_default_str();
  app.add_option("--relay-listen", a.relay_listen, "Relay board on TCP HOST:PORT instead of a pseudo-terminal");
  app.add_flag("--pty", a.pty, "Also serve the cycler on a pseudo-terminal (a serial line)");
  app.add_flag("--virtual-time", a.virtual_time,
               "Physics advances only when a client asks (hilstand.sim Advance_s), not with the wall clock");
  auto* seed_opt = app.add_option("--seed", seed, "Noise seed (overrides the rig file's)");
  pid_t parent_pid = 0;
  app.add_option("--parent-pid", parent_pid,
                 "Exit when the process PID dies (SIGTERM from the kernel); hilstand passes its own when it "
                 "starts the simulator")
      ->check(CLI::PositiveNumber);
  try {
    app.parse(argc, argv);
    if (parent_pid > 0) {
      ::prctl(PR_SET_PDEATHSIG, SIGTERM);
      if (::getppid() != parent_pid) return 1;  // it died before the request was made
    }
    if (*seed_opt) a.seed = seed;
    return run(a);
  } catch (const CLI::ParseError& e) {
    return app.exit(e);
  } catch (const hilstand::InputError& e) {
    fmt::print(stderr, "hilstand-sim: {}\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    fmt::print(stderr, "hilstand-sim: error: {}\n", e.what());
    return 1;
  }
}
