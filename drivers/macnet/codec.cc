#include "macnet/codec.h"

#include <fmt/format.h>

#include <cerrno>
#include <cmath>
#include <cstdlib>

namespace hilstand::macnet {
namespace {

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n'; }

// A byte that may stand outside a string in a message: JSON's structure,
// numbers and literals, and the NaN and infinities some servers write (read
// by mark_non_finite_numbers). Anything else is garbage inside an object.
bool json_byte_outside_string(char c) {
  static constexpr std::string_view kAllowed = "{}[]:,\"+-.0123456789aefilnrstuyAEFILNRSTUY";
  return is_space(c) || kAllowed.find(c) != std::string_view::npos;
}

Frame good(std::string text) { return {FrameStatus::kGood, std::move(text), {}}; }
Frame bad(std::string error) { return {FrameStatus::kBad, {}, std::move(error)}; }
Frame need_more() { return {}; }

// nlohmann's dump throws on invalid UTF-8 by default; replace it instead, so a
// garbage string the peer sent can be echoed in an error without throwing.
std::string dump(const Json& j) { return j.dump(-1, ' ', false, Json::error_handler_t::replace); }

bool valid_id(const Json& id) { return id.is_null() || id.is_string() || id.is_number_integer() || id.is_number_unsigned(); }

// A server that writes every number as a float may send id 7.0 for 7: taken as
// the integer when it is one exactly (JSON-RPC asks for no fractional part).
Json exact_integer(const Json& id) {
  if (const auto v = integer_value(id); v && id.is_number_float()) return Json(*v);
  return id;
}

Json error_json(const RpcError& e) {
  Json j = {{"code", e.code}, {"message", e.message}};
  if (!e.data.is_null()) j["data"] = e.data;
  return j;
}

// Parses one frame as a JSON object, refusing depth the framer did not see.
std::optional<Json> parse_object(std::string_view frame, RpcError& error) {
  int depth = 0;
  int max_depth = 0;
  bool in_string = false;
  bool escape = false;
  for (char c : frame) {
    if (in_string) {
      if (escape) escape = false;
      else if (c == '\\') escape = true;
      else if (c == '"') in_string = false;
    } else if (c == '"') {
      in_string = true;
    } else if (c == '{' || c == '[') {
      max_depth = std::max(max_depth, ++depth);
    } else if (c == '}' || c == ']') {
      --depth;
    }
  }
  if (max_depth > kMaxNesting) {
    error = {rpc_code::kParseError, fmt::format("Parse error: nested deeper than {}", kMaxNesting), {}};
    return std::nullopt;
  }
  Json j = Json::parse(frame.begin(), frame.end(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    error = {rpc_code::kParseError, "Parse error", {}};
    return std::nullopt;
  }
  if (!j.is_object()) {
    error = {rpc_code::kInvalidRequest, "Invalid Request: not a JSON object", {}};
    return std::nullopt;
  }
  return j;
}

bool check_version(const Json& j, RpcError& error) {
  auto it = j.find("jsonrpc");
  if (it == j.end() || !it->is_string() || it->get_ref<const std::string&>() != "2.0") {
    error = {rpc_code::kInvalidRequest, "Invalid Request: \"jsonrpc\" must be \"2.0\"", {}};
    return false;
  }
  return true;
}

}  // namespace

std::optional<std::int64_t> integer_value(const Json& j) {
  if (j.is_number_integer()) return j.get<std::int64_t>();
  if (j.is_number_float()) {
    const double v = j.get<double>();
    // Exactly an integer, and within the doubles that hold every integer exactly.
    if (std::isfinite(v) && v == std::floor(v) && std::abs(v) <= 9007199254740992.0) {
      return static_cast<std::int64_t>(v);
    }
  }
  return std::nullopt;
}

void JsonFramer::reset_scan() {
  scan_pos_ = 0;
  scanned_total_ = 0;
  brace_depth_ = 0;
  nesting_ = 0;
  in_object_ = false;
  in_string_ = false;
  escape_ = false;
  discarding_ = false;
}

Frame JsonFramer::next() {
  for (;;) {
    if (!in_object_) {
      std::size_t start = 0;
      while (start < buffer_.size() && is_space(buffer_[start])) ++start;
      if (start == buffer_.size()) {
        buffer_.clear();
        return need_more();
      }
      if (buffer_[start] != '{') {
        std::size_t brace = buffer_.find('{', start);
        std::size_t dropped = (brace == std::string::npos ? buffer_.size() : brace) - start;
        buffer_.erase(0, brace == std::string::npos ? buffer_.size() : brace);
        if (in_garbage_) continue;  // the same run of garbage, already reported
        in_garbage_ = true;
        return bad(fmt::format("garbage before a {}: {} byte(s) not starting with '{{' dropped", noun_, dropped));
      }
      buffer_.erase(0, start);
      in_object_ = true;
      scan_pos_ = 0;
    }
    for (; scan_pos_ < buffer_.size(); ++scan_pos_) {
      const char c = buffer_[scan_pos_];
      // A control byte in a string (a line end in an unclosed one) or a byte no
      // JSON has outside one: not a message but garbage that began with '{'.
      // Dropped through that byte, so the message after it is still framed.
      if (in_string_ ? static_cast<unsigned char>(c) < 0x20 : !json_byte_outside_string(c)) {
        const bool was_discarding = discarding_;
        const bool was_in_string = in_string_;
        const std::size_t dropped = scanned_total_ + scan_pos_ + 1;
        buffer_.erase(0, scan_pos_ + 1);
        reset_scan();
        if (was_discarding || in_garbage_) break;  // already reported
        in_garbage_ = true;
        return bad(fmt::format("garbage before a {}: {} byte(s) from a '{{' up to byte 0x{:02x}, which no {} has {} "
                               "a string, dropped",
                               noun_, dropped, static_cast<unsigned char>(c), noun_, was_in_string ? "in" : "outside"));
      }
      if (in_string_) {
        if (escape_) escape_ = false;
        else if (c == '\\') escape_ = true;
        else if (c == '"') in_string_ = false;
        continue;
      }
      if (c == '"') {
        in_string_ = true;
      } else if (c == '{' || c == '[') {
        if (c == '{') ++brace_depth_;
        if (++nesting_ > kMaxNesting && !discarding_) {
          discarding_ = true;
          ++scan_pos_;
          scanned_total_ += scan_pos_;
          buffer_.erase(0, scan_pos_);
          scan_pos_ = 0;
          return bad(fmt::format("{} nested deeper than {}: dropped", noun_, kMaxNesting));
        }
      } else if (c == '}' || c == ']') {
        if (nesting_ > 0) --nesting_;
        if (c == '}' && --brace_depth_ == 0) {
          const bool was_discarding = discarding_;
          const bool too_long = scanned_total_ + scan_pos_ + 1 > max_frame_bytes_;
          std::string text = buffer_.substr(0, scan_pos_ + 1);
          buffer_.erase(0, scan_pos_ + 1);
          reset_scan();
          if (!was_discarding && too_long) {
            return bad(fmt::format("{} longer than {} bytes: dropped", noun_, max_frame_bytes_));
          }
          if (!was_discarding) {
            in_garbage_ = false;
            return good(std::move(text));
          }
          break;  // the tail of a dropped object; look for the next one
        }
      }
    }
    if (!in_object_) continue;  // finished dropping an object
    // scan_pos_ == buffer_.size(): the object is incomplete.
    if (discarding_) {
      scanned_total_ += buffer_.size();
      buffer_.clear();
      scan_pos_ = 0;
      return need_more();
    }
    if (scanned_total_ + buffer_.size() > max_frame_bytes_) {
      discarding_ = true;
      scanned_total_ += buffer_.size();
      buffer_.clear();
      scan_pos_ = 0;
      return bad(fmt::format("{} longer than {} bytes: dropped", noun_, max_frame_bytes_));
    }
    return need_more();
  }
}

std::string encode_request(const Request& request) {
  Json j = {{"jsonrpc", "2.0"}, {"method", request.method}, {"params", request.params}, {"id", request.id}};
  return dump(j);
}

std::string encode_reply(const Reply& reply) { return encode_reply(Reply(reply)); }

std::string encode_reply(Reply&& reply) {
  // Moved, not copied, into the envelope: a simulator answers thousands a second.
  Json j = {{"jsonrpc", "2.0"}};
  if (reply.error) j["error"] = error_json(*reply.error);
  else j["result"] = reply.result ? std::move(*reply.result) : Json();
  j["id"] = std::move(reply.id);
  std::string text = dump(j);
  text += "\r\n";
  return text;
}

std::string encode_result(const Json& id, const Json& result) { return encode_reply({id, result, std::nullopt}); }

std::string encode_error(const Json& id, const RpcError& error) { return encode_reply({id, std::nullopt, error}); }

Parsed<Request> parse_request(std::string_view frame) {
  Parsed<Request> out;
  auto j = parse_object(frame, out.error);
  if (!j) return out;
  if (auto id = j->find("id"); id != j->end() && valid_id(*id)) out.id = *id;
  if (!check_version(*j, out.error)) return out;
  auto method = j->find("method");
  if (method == j->end() || !method->is_string()) {
    out.error = {rpc_code::kInvalidRequest, "Invalid Request: missing \"method\" string", {}};
    return out;
  }
  if (auto id = j->find("id"); id != j->end() && !valid_id(*id)) {
    out.error = {rpc_code::kInvalidRequest, "Invalid Request: \"id\" must be an integer, a string or null", {}};
    return out;
  }
  Request r;
  r.id = out.id;
  r.method = method->get<std::string>();
  if (auto params = j->find("params"); params != j->end()) {
    if (!params->is_object()) {
      out.error = {rpc_code::kInvalidParams, "Invalid params: \"params\" must be an object", {}};
      return out;
    }
    r.params = std::move(*params);  // j is ours and goes out of scope
  }
  out.value = std::move(r);
  return out;
}

Parsed<Reply> parse_reply(std::string_view frame) {
  Parsed<Reply> out;
  auto j = parse_object(frame, out.error);
  if (!j) return out;
  auto id = j->find("id");
  if (id == j->end() || !valid_id(exact_integer(*id))) {
    out.error = {rpc_code::kInvalidRequest, "reply has no valid \"id\"", {}};
    return out;
  }
  out.id = exact_integer(*id);
  if (!check_version(*j, out.error)) return out;
  auto result = j->find("result");
  auto error = j->find("error");
  if ((result == j->end()) == (error == j->end())) {
    out.error = {rpc_code::kInvalidRequest, "reply must hold exactly one of \"result\" and \"error\"", {}};
    return out;
  }
  Reply r;
  r.id = out.id;
  if (result != j->end()) {
    r.result = *result;
  } else {
    auto code = error->is_object() ? error->find("code") : error->end();
    auto message = error->is_object() ? error->find("message") : error->end();
    if (!error->is_object() || code == error->end() || !exact_integer(*code).is_number_integer() ||
        message == error->end() ||
        !message->is_string()) {
      out.error = {rpc_code::kInvalidRequest, "reply \"error\" must be an object with integer code and string message",
                   {}};
      return out;
    }
    RpcError e;
    e.code = exact_integer(*code).get<int>();
    e.message = message->get<std::string>();
    if (auto data = error->find("data"); data != error->end()) e.data = *data;
    r.error = std::move(e);
  }
  out.value = std::move(r);
  return out;
}

std::optional<std::string> mark_non_finite_numbers(std::string_view text) {
  auto token_char = [](char c) {
    return (c >= '0' && c <= '9') || (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '.' || c == '+' ||
           c == '-';
  };
  auto lower = [](std::string_view t) {
    std::string out(t);
    for (char& c : out) c = static_cast<char>(c >= 'A' && c <= 'Z' ? c - 'A' + 'a' : c);
    return out;
  };
  std::string out;
  bool marked = false;
  bool in_string = false;
  bool escape = false;
  std::size_t i = 0;
  while (i < text.size()) {
    const char c = text[i];
    if (in_string) {
      if (escape) escape = false;
      else if (c == '\\') escape = true;
      else if (c == '"') in_string = false;
      out += c;
      ++i;
      continue;
    }
    if (c == '"') {
      in_string = true;
      out += c;
      ++i;
      continue;
    }
    if (!token_char(c)) {
      out += c;
      ++i;
      continue;
    }
    std::size_t end = i;
    while (end < text.size() && token_char(text[end])) ++end;
    const std::string_view token = text.substr(i, end - i);
    const std::string t = lower(token[0] == '-' || token[0] == '+' ? token.substr(1) : token);
    bool non_finite = t == "nan" || t == "inf" || t == "infinity";
    if (!non_finite && !t.empty() && t[0] >= '0' && t[0] <= '9') {
      const std::string number(token);
      errno = 0;
      char* parsed_end = nullptr;
      const double v = std::strtod(number.c_str(), &parsed_end);
      non_finite = errno == ERANGE && std::isinf(v);
    }
    if (non_finite) {
      out += "\"\\u0001non-finite ";
      out += token;
      out += '"';
      marked = true;
    } else {
      out += token;
    }
    i = end;
  }
  if (!marked) return std::nullopt;
  return out;
}

Json macnet_params(int fclass, int fnum, std::optional<int> chan, const Json& extra) {
  Json j = {{"FClass", fclass}, {"FNum", fnum}};
  if (chan) j["Chan"] = *chan;
  if (extra.is_object()) {
    for (const auto& [key, value] : extra.items()) j[key] = value;
  }
  return j;
}

Parsed<Function> parse_function(const Json& params) {
  Parsed<Function> out;
  if (!params.is_object()) {
    out.error = {rpc_code::kInvalidParams, "params must be an object with FClass and FNum", {}};
    return out;
  }
  auto int_key = [&](const char* key, bool required, std::optional<int>& value) {
    auto it = params.find(key);
    if (it == params.end()) {
      if (required) out.error = {rpc_code::kInvalidParams, fmt::format("missing key \"{}\"", key), {}};
      return !required;
    }
    if (!it->is_number_integer() || it->get<std::int64_t>() < 0 || it->get<std::int64_t>() > 65535) {
      out.error = {rpc_code::kInvalidParams, fmt::format("\"{}\" must be an integer in 0..65535", key), {}};
      return false;
    }
    value = it->get<int>();
    return true;
  };
  std::optional<int> fclass, fnum, chan;
  if (!int_key("FClass", true, fclass) || !int_key("FNum", true, fnum) || !int_key("Chan", false, chan)) return out;
  out.value = Function{*fclass, *fnum, chan};
  return out;
}

}  // namespace hilstand::macnet
