#pragma once
// The live view's web server (Boost.Beast, HTTP/1.1, one thread of its own):
// the page, its data as Server-Sent Events, and the one request that changes
// anything, POST /stop. It reads the results database on its own read-only
// connection (LiveFeed) every poll_interval and never touches the run's
// loop: a Stop reaches the controller only through the callbacks given here.
//
//   GET  /                   the page (uPlot and its script inlined; no other fetch)
//   GET  /events             SSE: `overview` at once and whenever it changes
//   GET  /events?run=ID      SSE: `overview`, `snapshot` (the run so far), then `rows` as they are written
//   GET  /api/runs           the overview as JSON
//   GET  /api/runs/ID        one run so far as JSON (the `snapshot` event's data)
//   POST /stop[?run=ID]      stop one run, or all; needs the token (X-Hilstand-Token header or ?token=)
//
// Each SSE client has a bounded queue: a client that falls behind by more
// than max_client_queue_bytes, or whose write has not finished within
// write_timeout, is dropped (its socket closed) rather than waited for.

#include <atomic>
#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>

#include "web/listen_address.h"

namespace hilstand::web {

// The server could not start: the address, the database or the token.
class ServerError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct ServerOptions {
  std::string db_path;
  ListenAddress listen;  // loopback unless the user asks otherwise
  // The token the Stop button must present. Empty: a random one
  // (make_token). A non-loopback address needs one given by the user, and
  // then every request must present it, pages and events too.
  std::string token;
  // Stop one run (true when it was running here and is now stopping) and
  // stop every run. Called on the server's thread; both empty: a server that
  // cannot stop anything (hilstand serve) and says so.
  std::function<bool(std::int64_t run_id)> stop_run;
  std::function<void()> stop_all;
  std::function<void(const std::string&)> log;  // a line for the terminal (errors reading the database)
  std::string served_by = "hilstand";           // shown on the page: "hilstand run", "hilstand serve"

  std::chrono::milliseconds poll_interval{200};
  std::chrono::milliseconds keepalive_interval{15000};  // an SSE comment when nothing else was sent
  std::size_t max_client_queue_bytes = 32u << 20;        // a snapshot of a long run is a few MB
  std::chrono::milliseconds write_timeout{10000};
  std::size_t max_clients = 256;
  int socket_send_buffer_bytes = 0;  // SO_SNDBUF of each client socket; 0: the system's (tests make it small)
  // For tests: every request needs the token, as on a non-loopback address.
  bool token_for_every_request = false;
};

struct ServerStats {
  std::int64_t requests = 0;
  std::int64_t sse_clients = 0;        // connected now
  std::int64_t sse_clients_total = 0;  // ever connected
  std::int64_t clients_dropped = 0;    // dropped for falling behind or a write that did not finish
  std::int64_t polls = 0;
  std::int64_t poll_errors = 0;
  std::int64_t stop_requests_accepted = 0;
  std::int64_t stop_requests_refused = 0;
};

class LiveServer {
 public:
  // Opens the database (LiveFeed), binds and starts serving on a thread of
  // its own. Throws ServerError saying what to change.
  explicit LiveServer(ServerOptions options);
  ~LiveServer();  // stops serving and joins the thread
  LiveServer(const LiveServer&) = delete;
  LiveServer& operator=(const LiveServer&) = delete;

  unsigned short port() const;
  const std::string& token() const;
  // The address to open: http://HOST:PORT/?token=TOKEN.
  std::string url() const;
  ServerStats stats() const;

 private:
  class Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace hilstand::web
