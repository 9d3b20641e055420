#include "macnet/client.h"

#include <algorithm>
#include <type_traits>

#include <fmt/format.h>

#include "common/error.h"

namespace hilstand::macnet {
namespace {

using transport::IoResult;
using transport::IoStatus;

const char* mode_code(ChannelMode m) {
  switch (m) {
    case ChannelMode::kCharge: return "C";
    case ChannelMode::kDischarge: return "D";
    case ChannelMode::kRest: return "R";
  }
  return "R";
}

template <class T>
CallResult<T> fail_as(const CallResult<Json>& r) {
  CallResult<T> out;
  out.status = r.status;
  out.message = r.message;
  out.rpc_error = r.rpc_error;
  out.result_code = r.result_code;
  return out;
}

// Reads typed fields from a result object; remembers the first missing or
// ill-typed key so the caller reports one clear message.
class FieldReader {
 public:
  explicit FieldReader(const Json& j) : j_(j) {}
  double number(const char* key) {
    auto it = find(key);
    if (it == j_.end()) return 0;
    if (it->is_string() && it->get_ref<const std::string&>().starts_with(kNonFiniteMarker)) {
      // mark_non_finite_numbers: the cycler sent NaN, an infinity or an overflowing number.
      if (problem_.empty()) {
        problem_ = fmt::format("result \"{}\" is not a finite number: the cycler sent {}", key,
                               it->get_ref<const std::string&>().substr(kNonFiniteMarker.size()));
      }
      return 0;
    }
    if (!it->is_number()) return bad(key, "a number"), 0;
    return it->get<double>();
  }
  std::int64_t integer(const char* key) {
    auto it = find(key);
    if (it == j_.end()) return 0;
    const auto v = integer_value(*it);  // 2 or 2.0, as servers write it
    if (!v) return bad(key, "an integer"), 0;
    return *v;
  }
  std::string text(const char* key) {
    auto it = find(key);
    if (it == j_.end()) return {};
    if (it->is_string()) return it->get<std::string>();
    if (it->is_number()) return it->dump();
    return bad(key, "a string"), std::string();
  }
  std::vector<double> numbers(const char* key) {
    auto it = find(key);
    std::vector<double> out;
    if (it == j_.end()) return out;
    if (!it->is_array()) return bad(key, "an array of numbers"), out;
    for (const auto& v : *it) {
      if (v.is_string() && v.get_ref<const std::string&>().starts_with(kNonFiniteMarker)) {
        if (problem_.empty()) {
          problem_ = fmt::format("result \"{}\"[{}] is not a finite number: the cycler sent {}", key, out.size(),
                                 v.get_ref<const std::string&>().substr(kNonFiniteMarker.size()));
        }
        return {};
      }
      if (!v.is_number()) return bad(key, "an array of numbers"), std::vector<double>();
      out.push_back(v.get<double>());
    }
    return out;
  }
  const std::string& problem() const { return problem_; }

 private:
  Json::const_iterator find(const char* key) {
    if (!j_.is_object()) {
      if (problem_.empty()) problem_ = "result is not an object";
      return j_.end();
    }
    auto it = j_.find(key);
    if (it == j_.end() && problem_.empty()) problem_ = fmt::format("result lacks \"{}\"", key);
    return it;
  }
  void bad(const char* key, const char* what) {
    if (problem_.empty()) problem_ = fmt::format("result \"{}\" is not {}", key, what);
  }
  const Json& j_;
  std::string problem_;
};

template <class T>
CallResult<T> typed(const CallResult<Json>& r, T value, const FieldReader& reader, const std::string& what) {
  CallResult<T> out = fail_as<T>(r);
  if (!reader.problem().empty()) {
    out.status = CallStatus::kBadReply;
    out.message = fmt::format("{}: {}", what, reader.problem());
    return out;
  }
  out.value = std::move(value);
  return out;
}

void put(Json& j, const char* key, const std::optional<double>& v) {
  if (v) j[key] = *v;
}
void put(Json& j, const char* key, const std::optional<int>& v) {
  if (v) j[key] = *v;
}

}  // namespace

const char* to_string(CallStatus status) {
  switch (status) {
    case CallStatus::kOk: return "ok";
    case CallStatus::kTimeout: return "timeout";
    case CallStatus::kLinkDown: return "link down";
    case CallStatus::kRpcError: return "JSON-RPC error";
    case CallStatus::kBadReply: return "bad reply";
    case CallStatus::kRejected: return "rejected";
    case CallStatus::kTooFast: return "too fast (Result 3)";
    case CallStatus::kThrottled: return "throttled locally";
  }
  return "?";
}

MacNetClient::MacNetClient(std::unique_ptr<transport::ByteStream> stream, NowFn now, ClientOptions options)
    : stream_(std::move(stream)), now_(std::move(now)), options_(std::move(options)),
      framer_(options_.max_reply_bytes) {}

IoResult MacNetClient::connect() {
  if (stream_->is_open()) return {};
  framer_.clear();
  const IoResult r = transport::connect_with_backoff(
      *stream_, options_.reconnect, options_.sleep, [this](const transport::ConnectAttempt& a) {
        if (!a.result.ok()) ++counters_.connect_failures;
        if (options_.on_connect_attempt) options_.on_connect_attempt(a);
      });
  if (r.ok()) {
    if (connected_once_) ++counters_.reconnects;
    connected_once_ = true;
    last_traffic_ = std::chrono::steady_clock::now();
  }
  return r;
}

bool accepts_foreign_id(const Reply& reply, const Json& params, std::size_t in_flight,
                        const std::vector<std::int64_t>& recent_ids) {
  if (in_flight != 1 || reply.error || !reply.result || !reply.result->is_object() || !params.is_object()) return false;
  if (reply.id.is_number_integer() &&
      std::find(recent_ids.begin(), recent_ids.end(), reply.id.get<std::int64_t>()) != recent_ids.end()) {
    return false;
  }
  // A MacNet request names its function; anything else (hilstand.sim) has
  // nothing a reply could echo.
  if (!params.contains("FClass") || !params.contains("FNum")) return false;
  for (const char* key : {"FClass", "FNum", "Chan"}) {
    const auto asked = params.find(key);
    const auto echoed = reply.result->find(key);
    const bool has_asked = asked != params.end(), has_echoed = echoed != reply.result->end();
    if (has_asked != has_echoed) return false;
    if (has_asked && (!integer_value(*echoed) || integer_value(*asked) != integer_value(*echoed))) return false;
  }
  return true;
}

std::int64_t MacNetClient::take_id() {
  while (std::find(server_ids_.begin(), server_ids_.end(), next_id_) != server_ids_.end()) ++next_id_;
  return next_id_++;
}

void MacNetClient::close() {
  stream_->close();
  framer_.clear();
}

CallResult<Json> MacNetClient::call(const std::string& method, const Json& params) {
  return std::move(exchange({{method, params}}).front());
}

namespace {

using Requests = std::vector<std::pair<std::string, Json>>;

// A request for a message, cut short: an upload's text is no message.
std::string describe_request(const std::string& uri, const std::pair<std::string, Json>& request) {
  std::string text = request.second.dump();
  if (text.size() > 240) text = fmt::format("{}... ({} bytes)", text.substr(0, 200), text.size());
  return fmt::format("{} {} {}", uri, request.first, text);
}

void fail_all(std::vector<CallResult<Json>>& out, CallStatus status, const std::string& message) {
  for (auto& r : out) {
    r.status = status;
    r.message = message;
  }
}

}  // namespace

std::int64_t MacNetClient::idle_ms() const {
  return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now() - last_traffic_).count();
}

bool MacNetClient::open_for_exchange(std::vector<CallResult<Json>>& out) {
  if (stream_->is_open() && stream_->peer_closed()) {
    // A server that closes idle connections: reconnect before writing, rather
    // than send a request into a closed link. A link in use that closed was lost.
    ++counters_.closed_by_peer;
    const auto was_idle_ms = idle_ms();
    close();
    if (was_idle_ms < options_.closed_in_use_within.count()) {
      fail_all(out, CallStatus::kLinkDown,
               fmt::format("{}: link down: the cycler closed the connection {} ms after the last traffic (a link in "
                           "use, not an idle one); the next call reconnects",
                           stream_->uri(), was_idle_ms));
      return false;
    }
  }
  if (IoResult c = connect(); !c.ok()) {
    fail_all(out, CallStatus::kLinkDown, c.message);
    return false;
  }
  return true;
}

bool MacNetClient::send_requests(const Requests& requests, std::vector<std::int64_t>& ids,
                                 std::vector<CallResult<Json>>& out) {
  std::string bytes_out;
  for (std::size_t k = 0; k < requests.size(); ++k) {
    ids[k] = take_id();
    if (recent_ids_.size() == kRecentIds) recent_ids_.erase(recent_ids_.begin());
    recent_ids_.push_back(ids[k]);
    bytes_out += encode_request({ids[k], requests[k].first, requests[k].second});
  }
  const IoResult w = stream_->write(bytes_out, options_.reply_timeout);
  last_traffic_ = std::chrono::steady_clock::now();
  if (!w.ok()) {
    framer_.clear();
    if (w.status == IoStatus::kTimeout) ++counters_.timeouts;
    fail_all(out, w.status == IoStatus::kTimeout ? CallStatus::kTimeout : CallStatus::kLinkDown, w.message);
    return false;
  }
  counters_.requests_sent += requests.size();
  return true;
}

void MacNetClient::take_replies(const Requests& requests, const std::vector<std::int64_t>& ids,
                                std::vector<std::size_t>& pending, std::vector<CallResult<Json>>& out) {
  // A frame is taken from the framer only while a reply is awaited: one
  // that came with the last awaited reply stays there for the next call.
  while (!pending.empty()) {
    Frame f = framer_.next();
    if (f.status == FrameStatus::kNeedMore) break;
    if (f.status == FrameStatus::kBad) {
      ++counters_.bad_frames_dropped;
      continue;
    }
    Parsed<Reply> reply = parse_reply(f.text);
    if (!reply.ok()) {
      // NaN or 1e999 makes the reply invalid JSON; marked, it parses, and the
      // field reader names the reading instead of the call timing out.
      if (auto marked = mark_non_finite_numbers(f.text)) reply = parse_reply(*marked);
    }
    if (!reply.ok()) {
      ++counters_.bad_frames_dropped;
      continue;
    }
    auto match = std::find_if(pending.begin(), pending.end(),
                              [&](std::size_t k) { return reply.value->id == Json(ids[k]); });
    if (match == pending.end()) {
      // A foreign id is taken only with one request in flight: with several,
      // nothing but the id says which it answers.
      if (pending.size() != 1 || !accepts_foreign_id(*reply.value, requests[pending.front()].second, 1, recent_ids_)) {
        ++counters_.stale_replies_dropped;
        continue;
      }
      ++counters_.foreign_id_replies_accepted;
      if (const auto server_id = integer_value(reply.value->id);
          server_id && std::find(server_ids_.begin(), server_ids_.end(), *server_id) == server_ids_.end()) {
        if (server_ids_.size() == kServerIds) server_ids_.erase(server_ids_.begin());
        server_ids_.push_back(*server_id);
      }
      match = pending.begin();
    }
    const std::size_t k = *match;
    pending.erase(match);
    ++counters_.replies_matched;
    if (reply.value->error) {
      ++counters_.rpc_errors;
      out[k].status = CallStatus::kRpcError;
      out[k].rpc_error = reply.value->error;
      out[k].message = fmt::format("{}: error {} {}", describe_request(stream_->uri(), requests[k]),
                                   reply.value->error->code, reply.value->error->message);
    } else {
      out[k].value = std::move(*reply.value->result);
    }
  }
}

std::vector<CallResult<Json>> MacNetClient::exchange(const Requests& requests) {
  std::vector<CallResult<Json>> out(requests.size());
  if (requests.empty()) return out;
  if (requests.size() > 1 && counters_.foreign_id_replies_accepted > 0) {
    // A server that does not echo ids can only be matched one request at a
    // time: its link is not pipelined.
    for (std::size_t k = 0; k < requests.size(); ++k) out[k] = std::move(exchange({requests[k]}).front());
    return out;
  }
  if (!open_for_exchange(out)) return out;
  // Every request goes out in one write; the replies are matched by id, in
  // whatever order they come (pipelining: the cycler works on them while we wait).
  std::vector<std::int64_t> ids(requests.size());
  const auto was_idle_ms = idle_ms();
  if (!send_requests(requests, ids, out)) return out;
  std::vector<std::size_t> pending(requests.size());  // not yet answered, in request order
  for (std::size_t k = 0; k < pending.size(); ++k) pending[k] = k;
  // The I/O deadline is real time by nature (the bytes travel in real time);
  // only the throttle runs on the injected clock.
  const auto deadline = std::chrono::steady_clock::now() + options_.reply_timeout;
  std::string bytes;
  while (true) {
    take_replies(requests, ids, pending, out);
    if (pending.empty()) return out;
    const auto left = std::chrono::duration_cast<transport::Timeout>(deadline - std::chrono::steady_clock::now());
    IoResult r;
    if (left.count() <= 0) {
      stream_->close();  // a late reply must not be read as the next one's
      r = {IoStatus::kTimeout, 0, {}};
    } else {
      bytes.clear();
      r = stream_->read_some(bytes, left);
      framer_.feed(bytes);
      last_traffic_ = std::chrono::steady_clock::now();
    }
    if (r.ok()) continue;
    framer_.clear();
    for (std::size_t k : pending) {
      const std::string what = describe_request(stream_->uri(), requests[k]);
      if (r.status == IoStatus::kTimeout) {
        ++counters_.timeouts;
        out[k].status = CallStatus::kTimeout;
        out[k].message =
            fmt::format("{}: no reply to id {} within {} ms; link closed", what, ids[k], options_.reply_timeout.count());
      } else if (r.status == IoStatus::kClosed) {
        out[k].status = CallStatus::kLinkDown;
        out[k].message = fmt::format(
            "{}: {}: the cycler closed the connection before answering (the link had been idle {} ms before this "
            "request; a server that closes idle connections is reconnected by the next call)",
            what, r.message, was_idle_ms);
      } else {
        out[k].status = CallStatus::kLinkDown;
        out[k].message = fmt::format("{}: {}", what, r.message);
      }
    }
    return out;
  }
}

CallResult<Json> MacNetClient::macnet(int fclass, int fnum, std::optional<int> chan, const Json& extra) {
  CallResult<Json> r = call("MacNet", macnet_params(fclass, fnum, chan, extra));
  check_macnet_reply(r, fclass, fnum, chan);
  return r;
}

std::vector<CallResult<Json>> MacNetClient::macnet_many(const std::vector<MacNetRequest>& requests) {
  std::vector<std::pair<std::string, Json>> wire;
  wire.reserve(requests.size());
  for (const auto& q : requests) wire.emplace_back("MacNet", macnet_params(q.fclass, q.fnum, q.chan, q.extra));
  std::vector<CallResult<Json>> out = exchange(wire);
  for (std::size_t k = 0; k < out.size(); ++k) check_macnet_reply(out[k], requests[k].fclass, requests[k].fnum, requests[k].chan);
  return out;
}

void MacNetClient::check_macnet_reply(CallResult<Json>& r, int fclass, int fnum, std::optional<int> chan) const {
  if (!r.ok()) return;
  if (r.value.is_object()) {
    // The cycler echoes the function and channel it answers: a reply for
    // another channel (or another function) must not be read as this one's.
    auto echoed_differs = [&](const char* key, int asked) {
      auto it = r.value.find(key);
      return it != r.value.end() && integer_value(*it) != std::optional<std::int64_t>(asked);
    };
    for (const auto& [key, asked] : {std::pair<const char*, int>{"FClass", fclass}, {"FNum", fnum}}) {
      if (echoed_differs(key, asked)) {
        r.status = CallStatus::kBadReply;
        r.message = fmt::format("{} MacNet ({},{}) chan {}: the reply is for {} {}", stream_->uri(), fclass, fnum,
                                chan ? *chan : -1, key, r.value[key].dump());
        return;
      }
    }
    if (chan && echoed_differs("Chan", *chan)) {
      r.status = CallStatus::kBadReply;
      r.message = fmt::format("{} MacNet ({},{}) chan {}: the reply is for Chan {}", stream_->uri(), fclass, fnum,
                              *chan, r.value["Chan"].dump());
      return;
    }
    if (auto it = r.value.find("Result"); it != r.value.end() && integer_value(*it)) {
      r.result_code = static_cast<int>(*integer_value(*it));
      if (r.result_code != 0) {
        r.status = CallStatus::kRejected;
        r.message = fmt::format("{} MacNet ({},{}) chan {}: Result {}", stream_->uri(), fclass, fnum,
                                chan ? *chan : -1, r.result_code);
      }
    }
  }
}

CallResult<Json> MacNetClient::command(int fclass, int fnum, int chan, const Json& extra) {
  return macnet(fclass, fnum, chan, extra);
}

CallResult<SystemInfo> MacNetClient::system_info() {
  CallResult<Json> r = macnet(1, 2, std::nullopt);
  if (!r.ok()) return fail_as<SystemInfo>(r);
  FieldReader f(r.value);
  SystemInfo s;
  s.system_id = f.text("SystemID");
  s.system_type = static_cast<int>(f.integer("SystemType"));
  s.controller_boards = static_cast<int>(f.integer("ControllerBoards"));
  s.test_channels = static_cast<int>(f.integer("TestChannels"));
  s.aux_boards = static_cast<int>(f.integer("AuxBoards"));
  s.aux_channels = static_cast<int>(f.integer("AuxChannels"));
  return typed(r, s, f, fmt::format("{} MacNet (1,2)", uri()));
}

CallResult<ChannelReadings> MacNetClient::channel_readings(int chan) {
  return readings_from(command(4, 7, chan, Json::object()), chan);
}

std::vector<CallResult<ChannelReadings>> MacNetClient::channel_readings_many(const std::vector<int>& chans) {
  std::vector<MacNetRequest> q;
  for (int c : chans) q.push_back({4, 7, c, Json::object()});
  const auto replies = macnet_many(q);
  std::vector<CallResult<ChannelReadings>> out;
  out.reserve(chans.size());
  for (std::size_t k = 0; k < chans.size(); ++k) out.push_back(readings_from(replies[k], chans[k]));
  return out;
}

CallResult<ChannelReadings> MacNetClient::readings_from(const CallResult<Json>& r, int chan) const {
  if (!r.ok()) return fail_as<ChannelReadings>(r);
  FieldReader f(r.value);
  ChannelReadings c;
  c.chan = chan;
  visit_fields(c, [&f](const char* key, auto& value) {
    using T = std::remove_reference_t<decltype(value)>;
    if constexpr (std::is_floating_point_v<T>) {
      value = f.number(key);
    } else {
      value = static_cast<T>(f.integer(key));
    }
  });
  c.tester_time = f.text("TesterTime");
  return typed(r, c, f, fmt::format("{} MacNet (4,7) chan {}", uri(), chan));
}

std::pair<CallResult<ChannelReadings>, CallResult<AuxReadings>> MacNetClient::readings_and_aux(int chan) {
  const auto r = macnet_many({{4, 7, chan, Json::object()}, {4, 4, chan, Json::object()}});
  return {readings_from(r[0], chan), aux_from(r[1], chan)};
}

std::vector<std::pair<CallResult<ChannelReadings>, CallResult<AuxReadings>>> MacNetClient::readings_and_aux_many(
    const std::vector<int>& chans) {
  std::vector<MacNetRequest> q;
  q.reserve(2 * chans.size());
  for (int c : chans) {
    q.push_back({4, 7, c, Json::object()});
    q.push_back({4, 4, c, Json::object()});
  }
  const auto r = macnet_many(q);
  std::vector<std::pair<CallResult<ChannelReadings>, CallResult<AuxReadings>>> out;
  out.reserve(chans.size());
  for (std::size_t k = 0; k < chans.size(); ++k) {
    out.emplace_back(readings_from(r[2 * k], chans[k]), aux_from(r[2 * k + 1], chans[k]));
  }
  return out;
}

CallResult<AuxReadings> MacNetClient::aux_readings(int chan) {
  return aux_from(command(4, 4, chan, Json::object()), chan);
}

std::vector<CallResult<AuxReadings>> MacNetClient::aux_readings_many(const std::vector<int>& chans) {
  std::vector<MacNetRequest> q;
  for (int c : chans) q.push_back({4, 4, c, Json::object()});
  const auto replies = macnet_many(q);
  std::vector<CallResult<AuxReadings>> out;
  out.reserve(chans.size());
  for (std::size_t k = 0; k < chans.size(); ++k) out.push_back(aux_from(replies[k], chans[k]));
  return out;
}

CallResult<AuxReadings> MacNetClient::aux_from(const CallResult<Json>& r, int chan) const {
  if (!r.ok()) return fail_as<AuxReadings>(r);
  FieldReader f(r.value);
  AuxReadings a;
  a.chan = chan;
  a.values = f.numbers("AuxValues");
  const auto len = r.value.contains("Len") ? integer_value(r.value["Len"]) : std::nullopt;
  if (f.problem().empty() && len && *len != static_cast<std::int64_t>(a.values.size())) {
    CallResult<AuxReadings> out = fail_as<AuxReadings>(r);
    out.status = CallStatus::kBadReply;
    out.message = fmt::format("{} MacNet (4,4) chan {}: Len {} but {} AuxValues", uri(), chan, *len, a.values.size());
    return out;
  }
  return typed(r, a, f, fmt::format("{} MacNet (4,4) chan {}", uri(), chan));
}

CallResult<int> MacNetClient::suspend(int chan) {
  auto r = command(6, 3, chan, Json::object());
  auto out = fail_as<int>(r);
  out.value = r.result_code;
  return out;
}

CallResult<int> MacNetClient::resume(int chan) {
  auto r = command(6, 4, chan, Json::object());
  auto out = fail_as<int>(r);
  out.value = r.result_code;
  return out;
}

CallResult<int> MacNetClient::reset(int chan) {
  auto r = command(6, 5, chan, Json::object());
  auto out = fail_as<int>(r);
  out.value = r.result_code;
  return out;
}

CallResult<int> MacNetClient::start_direct_mode(int chan, const DirectModeStart& start) {
  if (start.test_name.empty() || start.test_name.size() > 25 ||
      std::any_of(start.test_name.begin(), start.test_name.end(),
                  [](char c) { return static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) > 0x7e; })) {
    throw InputError(fmt::format("MacNet (6,7) TestName '{}' must be 1 to 25 printable ASCII characters",
                                 start.test_name));
  }
  Json extra = {{"TestName", start.test_name}, {"ChMode", mode_code(start.mode)}};
  put(extra, "Current", start.current_a);
  put(extra, "Voltage", start.voltage_v);
  put(extra, "Power", start.power_w);
  put(extra, "Resistance", start.resistance_ohm);
  put(extra, "CurrentRange", start.current_range);
  put(extra, "DataTime", start.data_time_s);
  put(extra, "DataV", start.data_v_v);
  put(extra, "DataI", start.data_i_a);
  auto r = command(6, 7, chan, extra);
  auto out = fail_as<int>(r);
  out.value = r.result_code;
  return out;
}

TimePoint MacNetClient::next_set_point_time(int chan) const {
  if (chan < 0 || static_cast<std::size_t>(chan) >= last_set_point_.size() || !last_set_point_[chan]) {
    return TimePoint::min();
  }
  return *last_set_point_[chan] + options_.min_set_point_interval;
}

CallResult<int> MacNetClient::set_direct_output(int chan, const SetPoint& sp) {
  return std::move(set_direct_output_many({{chan, sp}}).front());
}

std::vector<CallResult<int>> MacNetClient::set_direct_output_many(const std::vector<std::pair<int, SetPoint>>& set_points) {
  const TimePoint now = now_();
  std::vector<CallResult<int>> out(set_points.size());
  std::vector<MacNetRequest> q;
  std::vector<std::size_t> sent;  // which of set_points each request is
  for (std::size_t k = 0; k < set_points.size(); ++k) {
    const auto& [chan, sp] = set_points[k];
    if (now < next_set_point_time(chan)) {
      ++counters_.throttled_locally;
      out[k].status = CallStatus::kThrottled;
      out[k].message = fmt::format("{} MacNet (6,8) chan {}: not sent, {} ms since the last (minimum {} ms)", uri(), chan,
                                   std::chrono::duration_cast<std::chrono::milliseconds>(
                                       now - *last_set_point_[static_cast<std::size_t>(chan)])
                                       .count(),
                                   options_.min_set_point_interval.count());
      continue;
    }
    Json extra = {{"ChMode", mode_code(sp.mode)}};
    put(extra, "Current", sp.current_a);
    put(extra, "Voltage", sp.voltage_v);
    put(extra, "Power", sp.power_w);
    put(extra, "Resistance", sp.resistance_ohm);
    put(extra, "CurrentRange", sp.current_range);
    if (chan >= 0) {
      if (static_cast<std::size_t>(chan) >= last_set_point_.size()) last_set_point_.resize(chan + 1);
      last_set_point_[static_cast<std::size_t>(chan)] = now;  // the cycler counts from when it receives one
    }
    q.push_back({6, 8, chan, std::move(extra)});
    sent.push_back(k);
  }
  const auto replies = macnet_many(q);
  for (std::size_t n = 0; n < replies.size(); ++n) {
    const auto& r = replies[n];
    CallResult<int>& o = out[sent[n]];
    o = fail_as<int>(r);
    o.value = r.result_code;
    if (r.status == CallStatus::kRejected && r.result_code == 3) {
      ++counters_.too_fast_rejections;
      o.status = CallStatus::kTooFast;
    }
  }
  return out;
}

CallResult<std::vector<StatusEntry>> MacNetClient::statuses(int first, int len) {
  CallResult<Json> r = macnet(4, 1, first, Json{{"Len", len}});
  if (!r.ok()) return fail_as<std::vector<StatusEntry>>(r);
  std::vector<StatusEntry> all;
  std::string problem;
  const auto it = r.value.find("Status");
  if (it == r.value.end() || !it->is_array()) {
    problem = "result lacks \"Status\" (an array)";
  } else {
    for (const auto& e : *it) {
      FieldReader f(e);
      StatusEntry st;
      st.chan = static_cast<int>(f.integer("Chan"));
      st.rf1 = static_cast<int>(f.integer("RF1"));
      st.rf2 = static_cast<int>(f.integer("RF2"));
      st.stat = static_cast<int>(f.integer("Stat"));
      if (!f.problem().empty()) {
        problem = f.problem();
        break;
      }
      all.push_back(st);
    }
    if (problem.empty() && all.size() != static_cast<std::size_t>(len)) {
      problem = fmt::format("{} statuses for Len {}", all.size(), len);
    }
  }
  CallResult<std::vector<StatusEntry>> out = fail_as<std::vector<StatusEntry>>(r);
  if (!problem.empty()) {
    out.status = CallStatus::kBadReply;
    out.message = fmt::format("{} MacNet (4,1) chan {} Len {}: {}", uri(), first, len, problem);
    return out;
  }
  out.value = std::move(all);
  return out;
}

CallResult<SafetyLimits> MacNetClient::set_safety_limits(int chan, const SafetyLimits& l) {
  Json extra = Json::object();
  visit_fields(l, [&extra](const char* key, double value) { extra[key] = value; });
  auto r = command(6, 10, chan, extra);
  if (!r.ok()) return fail_as<SafetyLimits>(r);
  FieldReader f(r.value);
  SafetyLimits taken;
  visit_fields(taken, [&f](const char* key, double& value) { value = f.number(key); });
  return typed(r, taken, f, fmt::format("{} MacNet (6,10) chan {}", uri(), chan));
}

}  // namespace hilstand::macnet
