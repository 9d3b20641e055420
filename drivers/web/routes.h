#pragma once
// What the live view's server answers to each request, with no socket in
// sight: the server (server.cc) reads a request off the wire into a
// Request, asks route(), and writes the Reply or opens the event stream it
// names. The rules of the table in server.h, the token, the methods and the
// Host check (DNS rebinding) are all here, and testable on their own
// (tests/web/routes_test.cc).

#include <cstdint>
#include <functional>
#include <optional>
#include <string>

#include "records/records.h"
#include "web/request_target.h"

namespace hilstand::web {

// A request as read off the wire.
struct Request {
  std::string method;        // "GET", "POST", ...
  std::string target;        // as sent: "/api/runs/3?token=..."
  std::string token_header;  // X-Hilstand-Token; empty when absent
  std::string host;          // the Host header
};

enum class StopCount { kNone, kAccepted, kRefused };

struct Reply {
  int status = 200;
  std::string body;
  std::string content_type = "text/plain; charset=utf-8";
  std::string allow;  // the Allow header of a 405; empty: none
  // GET /events: the server opens an event stream for this target instead of replying.
  std::optional<RequestTarget> stream;
  StopCount stop = StopCount::kNone;  // how a /stop request counts in the server's stats
};

// What the routes read and call: the server's database feed and options.
struct RouteContext {
  std::string db_path;    // named in messages
  std::string served_by;  // "hilstand run", "hilstand serve"
  std::string token;
  bool every_request_needs_token = false;  // a non-loopback address: pages and events too
  std::string listen_host;                 // the address asked for, which the Host check also accepts
  unsigned short port = 0;
  const std::string* page = nullptr;  // the page's HTML
  // The feed (LiveFeed in the server): the overview, a run so far (nullopt:
  // no such run), a run's outcome as the page shows it (nullopt: no such run).
  std::function<std::string()> overview_json;
  std::function<std::optional<std::string>(std::int64_t)> run_json;
  std::function<std::optional<RunOutcome>(std::int64_t)> state;
  // The controller's stops (ServerOptions); both empty: a server that cannot stop anything.
  std::function<bool(std::int64_t)> stop_run;
  std::function<void()> stop_all;
};

Reply route(const Request& request, const RouteContext& context);

}  // namespace hilstand::web
