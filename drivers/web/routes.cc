#include "web/routes.h"

#include <fmt/format.h>

#include "web/token.h"

namespace hilstand::web {
namespace {

// HTTP status codes, by name.
constexpr int kOk = 200, kAccepted = 202, kBadRequest = 400, kForbidden = 403, kNotFound = 404,
              kMethodNotAllowed = 405, kConflict = 409, kMisdirected = 421, kInternalError = 500;

Reply text(int status, std::string body) {
  Reply r;
  r.status = status;
  r.body = std::move(body);
  return r;
}

Reply stop_refused(std::string body) {
  Reply r = text(kForbidden, std::move(body));
  r.stop = StopCount::kRefused;
  return r;
}

Reply stop_accepted(std::string body) {
  Reply r = text(kAccepted, std::move(body));
  r.stop = StopCount::kAccepted;
  return r;
}

// POST /stop[?run=ID]; the token was checked as `token_ok`.
Reply stop(const RequestTarget& target, bool token_ok, const RouteContext& c) {
  if (!c.stop_run && !c.stop_all) {
    return stop_refused(fmt::format("{} only reads the database and cannot stop a run: stop it from the `hilstand "
                                    "run` that drives it (its page, or Ctrl-C in its terminal)",
                                    c.served_by));
  }
  if (!token_ok) {
    return stop_refused(
        "refused: a stop needs the token; open the page with the address hilstand printed on its terminal "
        "(http://HOST:PORT/?token=...)");
  }
  const std::string* run_text = target.param("run");
  if (!run_text) {
    if (c.stop_all) c.stop_all();
    return stop_accepted("stopping every run safely, as Ctrl-C does");
  }
  const auto run = parse_run_id(*run_text);
  if (!run) return text(kBadRequest, fmt::format("run '{}' is not a run id (a whole number)", *run_text));
  const std::optional<RunOutcome> state = c.state(*run);
  if (!state) return text(kNotFound, fmt::format("there is no run {} in {}", *run, c.db_path));
  if (*state != RunOutcome::kRunning) {
    return text(kConflict, fmt::format("run {} is not running ({})", *run, to_string(*state)));
  }
  if (!c.stop_run || !c.stop_run(*run)) {
    return text(kConflict, fmt::format("run {} is not run by this controller", *run));
  }
  return stop_accepted(fmt::format("stopping run {} safely, as Ctrl-C does", *run));
}

// A loopback server answers only to its own names, so a web page whose name
// was pointed at 127.0.0.1 (DNS rebinding) cannot read it.
bool host_is_ours(const std::string& host, const RouteContext& c) {
  const std::string port = fmt::format(":{}", c.port);
  return host == "127.0.0.1" + port || host == "localhost" + port || host == "[::1]" + port ||
         host == c.listen_host + port;
}

// GET /api/runs/ID.
Reply run_json(std::string_view id_text, const RouteContext& c) {
  const auto run = parse_run_id(id_text);
  if (!run) return text(kBadRequest, "write /api/runs/ID with a run id");
  try {
    std::optional<std::string> j = c.run_json(*run);
    if (!j) return text(kNotFound, fmt::format("there is no run {} in {}", *run, c.db_path));
    Reply r = text(kOk, std::move(*j));
    r.content_type = "application/json";
    return r;
  } catch (const std::exception& e) {
    return text(kInternalError, fmt::format("reading run {}: {}", *run, e.what()));
  }
}

}  // namespace

Reply route(const Request& request, const RouteContext& c) {
  std::string error;
  const std::optional<RequestTarget> target = parse_target(request.target, error);
  if (!target) return text(kBadRequest, error);
  const std::string* query_token = target->param("token");
  const bool token_ok = token_matches(request.token_header.empty() && query_token ? *query_token
                                                                                  : request.token_header,
                                      c.token);
  if (c.every_request_needs_token && !token_ok) {
    return text(kForbidden,
                "this server needs its token on every request: open the address hilstand printed, with ?token=...");
  }
  if (target->path == "/stop") {
    if (request.method != "POST") {
      Reply r = text(kMethodNotAllowed, "/stop takes POST only");
      r.allow = "POST";
      return r;
    }
    return stop(*target, token_ok, c);
  }
  if (request.method != "GET") {
    Reply r = text(kMethodNotAllowed, fmt::format("{} takes GET only; the only request that changes anything is "
                                                  "POST /stop",
                                                  target->path));
    r.allow = "GET";
    return r;
  }
  if (!c.every_request_needs_token && !host_is_ours(request.host, c)) {
    return text(kMisdirected, fmt::format("this server answers to 127.0.0.1:{0} or localhost:{0}, not to '{1}'",
                                          c.port, request.host));
  }
  if (target->path == "/") {
    Reply r = text(kOk, c.page ? *c.page : std::string());
    r.content_type = "text/html; charset=utf-8";
    return r;
  }
  if (target->path == "/events") {
    Reply r;
    r.stream = *target;
    return r;
  }
  if (target->path == "/api/runs") {
    Reply r = text(kOk, c.overview_json());
    r.content_type = "application/json";
    return r;
  }
  if (target->path.starts_with("/api/runs/")) return run_json(std::string_view(target->path).substr(10), c);
  return text(kNotFound, fmt::format("nothing at {}: the page is at /, its events at /events", target->path));
}

}  // namespace hilstand::web
