#include "web/server.h"

#include <utility>  // before Asio: Boost 1.74's awaitable.hpp uses std::exchange without it

#include <boost/asio.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <fmt/format.h>

#include <array>
#include <deque>
#include <future>
#include <set>
#include <thread>

#include "report/assets.h"
#include "web/assets.h"
#include "web/live_feed.h"
#include "web/request_target.h"
#include "web/routes.h"
#include "web/sse.h"
#include "web/token.h"

namespace hilstand::web {
namespace {

namespace asio = boost::asio;
namespace beast = boost::beast;
namespace http = beast::http;
using tcp = asio::ip::tcp;

constexpr std::chrono::seconds kRequestTimeout{10};
constexpr std::size_t kHeaderLimit = 8 * 1024;
constexpr std::size_t kBodyLimit = 4 * 1024;

// The page: uPlot, its styles and the page's own script and styles inlined,
// so it fetches nothing but its event stream and the stop request.
std::string page_html() {
  std::string html;
  html += "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">\n";
  html += "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n";
  html += "<title>hilstand live</title>\n<style>\n";
  html += report::assets::kUplotCss;
  html += "\n</style>\n<style>\n";
  html += assets::kLiveCss;
  html += "\n</style>\n</head><body>\n<div id=\"live\"></div>\n<script>\n";
  html += report::assets::kUplotJs;
  html += "\n</script>\n<script>\n";
  html += assets::kLiveJs;
  html += "\n</script>\n</body></html>\n";
  return html;
}

constexpr const char* kPagePolicy =
    "default-src 'none'; script-src 'unsafe-inline'; style-src 'unsafe-inline'; connect-src 'self'; img-src data: "
    "blob:; base-uri 'none'; form-action 'none'; frame-ancestors 'none'";

}  // namespace

class LiveServer::Impl {
 public:
  class Session;
  class SseClient;

  explicit Impl(ServerOptions options);
  ~Impl();

  void start();
  void accept();
  void poll();       // poll_once, then again after poll_interval
  void poll_once();  // reads what was written since the last and sends it
  void keepalive();
  void handle(std::shared_ptr<Session> session, http::request<http::string_body>& req);
  void open_stream(std::shared_ptr<Session> session, const RequestTarget& target);
  bool watched(std::int64_t run_id) const;

  ServerOptions o;
  bool every_request_needs_token = false;
  std::string page;
  asio::io_context io;  // first: destroyed last, after every socket and timer below
  tcp::acceptor acceptor{io};
  asio::steady_timer poll_timer{io};
  asio::steady_timer keepalive_timer{io};
  std::unique_ptr<LiveFeed> feed;
  std::set<std::shared_ptr<SseClient>> clients;  // the server thread's only
  std::chrono::steady_clock::time_point last_sent{};
  unsigned short bound_port = 0;  // set before the thread starts, read by any
  RouteContext routes;            // what handle() answers with (routes.h), set with bound_port

  struct AtomicStats {
    std::atomic<std::int64_t> requests{0}, sse_clients{0}, sse_clients_total{0}, clients_dropped{0}, polls{0},
        poll_errors{0}, stops_accepted{0}, stops_refused{0};
  } stats;
  std::thread thread;
};

// One HTTP request on one connection (Connection: close): read, answer, close;
// or hand the socket to an SseClient.
class LiveServer::Impl::Session : public std::enable_shared_from_this<Session> {
 public:
  Session(Impl& server, tcp::socket socket) : server_(server), stream_(std::move(socket)) {}

  void start() {
    parser_.header_limit(kHeaderLimit);
    parser_.body_limit(kBodyLimit);
    stream_.expires_after(kRequestTimeout);
    http::async_read(stream_, buffer_, parser_, [self = shared_from_this()](beast::error_code ec, std::size_t) {
      self->on_read(ec);
    });
  }

  template <class Body>
  void send(http::response<Body>&& res) {
    auto shared = std::make_shared<http::response<Body>>(std::move(res));
    stream_.expires_after(kRequestTimeout);
    http::async_write(stream_, *shared, [self = shared_from_this(), shared](beast::error_code ec, std::size_t) {
      if (ec) {
        self->stream_.close();
        return;
      }
      // A lingering close: end our side, then read until the client ends
      // its own (at most a second), so a request body left unread (413)
      // does not reset the connection before the client has read the answer.
      beast::error_code ignored;
      self->stream_.socket().shutdown(tcp::socket::shutdown_send, ignored);
      self->stream_.expires_after(std::chrono::seconds(1));
      self->drain();
    });
  }

  void drain() {
    stream_.async_read_some(asio::buffer(discard_), [self = shared_from_this()](beast::error_code ec, std::size_t) {
      if (ec) {
        self->stream_.close();
      } else {
        self->drain();
      }
    });
  }

  // A text answer with the headers every answer carries.
  void reply(http::status status, std::string body, std::string_view type = "text/plain; charset=utf-8",
             std::string_view allow = {}) {
    http::response<http::string_body> res{status, 11};
    res.set(http::field::server, "hilstand");
    res.set(http::field::content_type, std::string(type));
    res.set(http::field::cache_control, "no-store");
    res.set("X-Content-Type-Options", "nosniff");
    res.set("Referrer-Policy", "no-referrer");
    if (!allow.empty()) res.set(http::field::allow, std::string(allow));
    if (type.rfind("text/html", 0) == 0) res.set("Content-Security-Policy", kPagePolicy);
    res.keep_alive(false);
    if (type.rfind("text/plain", 0) == 0 && (body.empty() || body.back() != '\n')) body.push_back('\n');
    res.body() = std::move(body);
    res.prepare_payload();
    send(std::move(res));
  }

  tcp::socket release() { return stream_.release_socket(); }

 private:
  void on_read(beast::error_code ec) {
    if (ec == http::error::end_of_stream || ec == beast::error::timeout || ec == asio::error::operation_aborted) {
      stream_.close();
      return;
    }
    ++server_.stats.requests;
    if (ec == http::error::body_limit) {
      reply(http::status::payload_too_large, fmt::format("the request body is over {} bytes", kBodyLimit));
      return;
    }
    if (ec == http::error::header_limit) {
      reply(http::status::request_header_fields_too_large, fmt::format("the request headers are over {} bytes", kHeaderLimit));
      return;
    }
    if (ec) {
      reply(http::status::bad_request, fmt::format("not an HTTP/1.1 request this server can read: {}", ec.message()));
      return;
    }
    stream_.expires_never();
    auto req = parser_.release();
    server_.handle(shared_from_this(), req);
  }

  Impl& server_;
  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  http::request_parser<http::string_body> parser_;
  std::array<char, 1024> discard_{};
};

// One event-stream client: a bounded queue of frames, written one at a time.
class LiveServer::Impl::SseClient : public std::enable_shared_from_this<SseClient> {
 public:
  SseClient(Impl& server, tcp::socket socket, std::optional<std::int64_t> run)
      : server_(server), socket_(std::move(socket)), timer_(server.io), run_(run) {}

  std::optional<std::int64_t> run() const { return run_; }

  void start() {
    if (server_.o.socket_send_buffer_bytes > 0) {
      boost::system::error_code ignored;
      socket_.set_option(asio::socket_base::send_buffer_size(server_.o.socket_send_buffer_bytes), ignored);
    }
    watch_for_close();
  }

  void push(std::shared_ptr<const std::string> frame) {
    if (closed_) return;
    if (queued_bytes_ + frame->size() > server_.o.max_client_queue_bytes) {
      drop(true);
      return;
    }
    queued_bytes_ += frame->size();
    queue_.push_back(std::move(frame));
    if (!writing_) write_next();
  }

  void close() { drop(false); }

 private:
  void write_next() {
    writing_ = true;
    timer_.expires_after(server_.o.write_timeout);
    timer_.async_wait([weak = weak_from_this()](boost::system::error_code ec) {
      if (ec) return;  // cancelled: the write finished
      if (auto self = weak.lock()) self->drop(true);
    });
    asio::async_write(socket_, asio::buffer(*queue_.front()),
                      [self = shared_from_this()](boost::system::error_code ec, std::size_t) {
                        self->timer_.cancel();
                        if (self->closed_) return;
                        if (ec) {
                          self->drop(false);
                          return;
                        }
                        self->queued_bytes_ -= self->queue_.front()->size();
                        self->queue_.pop_front();
                        if (self->queue_.empty()) {
                          self->writing_ = false;
                        } else {
                          self->write_next();
                        }
                      });
  }

  // The client sends nothing after its request: a read that ends means it went away.
  void watch_for_close() {
    socket_.async_read_some(asio::buffer(discard_), [self = shared_from_this()](boost::system::error_code ec, std::size_t) {
      if (self->closed_) return;
      if (ec) {
        self->drop(false);
      } else {
        self->watch_for_close();
      }
    });
  }

  void drop(bool slow) {
    if (closed_) return;
    closed_ = true;
    if (slow) ++server_.stats.clients_dropped;
    --server_.stats.sse_clients;
    boost::system::error_code ignored;
    socket_.shutdown(tcp::socket::shutdown_both, ignored);
    socket_.close(ignored);
    timer_.cancel();
    queue_.clear();
    server_.clients.erase(shared_from_this());
  }

  Impl& server_;
  tcp::socket socket_;
  asio::steady_timer timer_;
  std::optional<std::int64_t> run_;
  std::deque<std::shared_ptr<const std::string>> queue_;
  std::size_t queued_bytes_ = 0;
  bool writing_ = false;
  bool closed_ = false;
  std::array<char, 256> discard_{};
};

LiveServer::Impl::Impl(ServerOptions options) : o(std::move(options)), page(page_html()) {
  const bool loopback = o.listen.loopback();
  if (!loopback && o.token.empty()) {
    throw ServerError(fmt::format(
        "refusing to serve on {} without a token: it is not a loopback address, so anyone who can reach it could "
        "read the runs and stop a stand. Give a token (--token-file FILE, at least 16 characters), which every "
        "request must then present, or serve on 127.0.0.1",
        o.listen.host));
  }
  if (!o.token.empty() && o.token.size() < 16) {
    throw ServerError("the token must be at least 16 characters (a random one: `openssl rand -hex 16`)");
  }
  every_request_needs_token = !loopback || o.token_for_every_request;
  if (o.token.empty()) o.token = make_token();
  FeedOptions feed_options;
  feed_options.can_stop = static_cast<bool>(o.stop_run) || static_cast<bool>(o.stop_all);
  feed_options.served_by = o.served_by;
  try {
    feed = std::make_unique<LiveFeed>(o.db_path, feed_options);
  } catch (const std::exception& e) {
    throw ServerError(fmt::format("the live view cannot read {}: {}", o.db_path, e.what()));
  }
  boost::system::error_code ec;
  const tcp::endpoint endpoint(asio::ip::make_address(o.listen.host, ec), o.listen.port);
  if (ec) throw ServerError(fmt::format("'{}' is not an IP address", o.listen.host));
  acceptor.open(endpoint.protocol(), ec);
  if (!ec) acceptor.set_option(asio::socket_base::reuse_address(true), ec);
  if (!ec) acceptor.bind(endpoint, ec);
  if (!ec) acceptor.listen(asio::socket_base::max_listen_connections, ec);
  if (ec) {
    throw ServerError(fmt::format("cannot listen on {}:{}: {}{}", o.listen.host, o.listen.port, ec.message(),
                                  ec == asio::error::address_in_use ? " (another program has the port: choose another, "
                                                                      "or 0 for any free one)"
                                                                    : ""));
  }
  bound_port = acceptor.local_endpoint().port();

  routes.db_path = o.db_path;
  routes.served_by = o.served_by;
  routes.token = o.token;
  routes.every_request_needs_token = every_request_needs_token;
  routes.listen_host = o.listen.host;
  routes.port = bound_port;
  routes.page = &page;
  routes.overview_json = [this] { return feed->overview_json(); };
  routes.run_json = [this](std::int64_t run) { return feed->run_json(run); };
  routes.state = [this](std::int64_t run) { return feed->state(run); };
  routes.stop_run = o.stop_run;
  routes.stop_all = o.stop_all;
}

LiveServer::Impl::~Impl() {
  if (thread.joinable()) {
    // One last read, so the pages show how the runs ended, and a moment for
    // the writes; bounded, as everything here.
    auto polled = std::make_shared<std::promise<void>>();
    asio::post(io, [this, polled] {
      poll_once();
      polled->set_value();
    });
    if (polled->get_future().wait_for(std::chrono::seconds(1)) == std::future_status::ready) {
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
  }
  io.stop();
  if (thread.joinable()) thread.join();
  boost::system::error_code ignored;
  acceptor.close(ignored);
  auto all = clients;
  for (const auto& c : all) c->close();
}

void LiveServer::Impl::start() {
  accept();
  poll_timer.expires_after(o.poll_interval);
  poll_timer.async_wait([this](boost::system::error_code ec) {
    if (!ec) poll();
  });
  keepalive();
  thread = std::thread([this] { io.run(); });
}

void LiveServer::Impl::accept() {
  acceptor.async_accept([this](boost::system::error_code ec, tcp::socket socket) {
    if (ec == asio::error::operation_aborted) return;
    if (!ec) {
      boost::system::error_code ignored;
      socket.set_option(tcp::no_delay(true), ignored);
      std::make_shared<Session>(*this, std::move(socket))->start();
    }
    accept();
  });
}

bool LiveServer::Impl::watched(std::int64_t run_id) const {
  for (const auto& c : clients) {
    if (c->run() == run_id) return true;
  }
  return false;
}

void LiveServer::Impl::poll() {
  poll_once();
  poll_timer.expires_after(o.poll_interval);
  poll_timer.async_wait([this](boost::system::error_code ec) {
    if (!ec) poll();
  });
}

void LiveServer::Impl::poll_once() {
  ++stats.polls;
  try {
    FeedUpdate update = feed->poll([this](std::int64_t id) { return watched(id); });
    auto snapshot = clients;  // a push may drop a client, which leaves the set
    if (update.overview) {
      auto frame = std::make_shared<const std::string>(sse_frame("overview", *update.overview));
      for (const auto& c : snapshot) c->push(frame);
    }
    for (auto& [id, rows] : update.rows) {
      auto frame = std::make_shared<const std::string>(sse_frame("rows", rows));
      for (const auto& c : snapshot) {
        if (c->run() == id) c->push(frame);
      }
    }
    if (update.overview || !update.rows.empty()) last_sent = std::chrono::steady_clock::now();
  } catch (const std::exception& e) {
    ++stats.poll_errors;
    if (o.log) o.log(fmt::format("live view: reading {} failed: {}", o.db_path, e.what()));
  }
}

void LiveServer::Impl::keepalive() {
  keepalive_timer.expires_after(o.keepalive_interval);
  keepalive_timer.async_wait([this](boost::system::error_code ec) {
    if (ec) return;
    auto frame = std::make_shared<const std::string>(sse_comment("keep-alive"));
    auto snapshot = clients;
    for (const auto& c : snapshot) c->push(frame);
    keepalive();
  });
}

void LiveServer::Impl::handle(std::shared_ptr<Session> session, http::request<http::string_body>& req) {
  Request request;
  request.method = std::string(req.method_string());
  request.target = std::string(req.target());
  if (auto it = req.find("X-Hilstand-Token"); it != req.end()) request.token_header = std::string(it->value());
  request.host = std::string(req[http::field::host]);
  Reply reply = route(request, routes);
  if (reply.stop == StopCount::kAccepted) ++stats.stops_accepted;
  if (reply.stop == StopCount::kRefused) ++stats.stops_refused;
  if (reply.stream) {
    open_stream(std::move(session), *reply.stream);
    return;
  }
  session->reply(static_cast<http::status>(reply.status), std::move(reply.body), reply.content_type, reply.allow);
}

void LiveServer::Impl::open_stream(std::shared_ptr<Session> session, const RequestTarget& target) {
  std::optional<std::int64_t> run;
  std::optional<std::string> snapshot;
  if (const std::string* text = target.param("run")) {
    run = parse_run_id(*text);
    if (!run) {
      session->reply(http::status::bad_request, fmt::format("run '{}' is not a run id (a whole number)", *text));
      return;
    }
    try {
      snapshot = feed->run_json(*run);
    } catch (const std::exception& e) {
      session->reply(http::status::internal_server_error, fmt::format("reading run {}: {}", *run, e.what()));
      return;
    }
    if (!snapshot) {
      session->reply(http::status::not_found, fmt::format("there is no run {} in {}", *run, o.db_path));
      return;
    }
  }
  if (clients.size() >= o.max_clients) {
    session->reply(http::status::service_unavailable,
                   fmt::format("{} pages are open already; close one and reload", o.max_clients));
    return;
  }
  auto client = std::make_shared<SseClient>(*this, session->release(), run);
  clients.insert(client);
  ++stats.sse_clients;
  ++stats.sse_clients_total;
  client->start();
  client->push(std::make_shared<const std::string>(
      "HTTP/1.1 200 OK\r\nServer: hilstand\r\nContent-Type: text/event-stream; charset=utf-8\r\n"
      "Cache-Control: no-store\r\nX-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\nretry: 2000\n\n"));
  client->push(std::make_shared<const std::string>(sse_frame("overview", feed->overview_json())));
  if (snapshot) client->push(std::make_shared<const std::string>(sse_frame("snapshot", *snapshot)));
}

LiveServer::LiveServer(ServerOptions options) : impl_(std::make_unique<Impl>(std::move(options))) { impl_->start(); }

LiveServer::~LiveServer() = default;

unsigned short LiveServer::port() const { return impl_->bound_port; }

const std::string& LiveServer::token() const { return impl_->o.token; }

std::string LiveServer::url() const {
  const std::string& h = impl_->o.listen.host;
  const std::string host = h.find(':') != std::string::npos ? fmt::format("[{}]", h) : h;
  return fmt::format("http://{}:{}/?token={}", host, port(), token());
}

ServerStats LiveServer::stats() const {
  const auto& s = impl_->stats;
  ServerStats out;
  out.requests = s.requests.load();
  out.sse_clients = s.sse_clients.load();
  out.sse_clients_total = s.sse_clients_total.load();
  out.clients_dropped = s.clients_dropped.load();
  out.polls = s.polls.load();
  out.poll_errors = s.poll_errors.load();
  out.stop_requests_accepted = s.stops_accepted.load();
  out.stop_requests_refused = s.stops_refused.load();
  return out;
}

}  // namespace hilstand::web
