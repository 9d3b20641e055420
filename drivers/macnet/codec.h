#pragma once
// MacNet JSON-RPC 2.0 codec: framing and message encode/parse. Pure (bytes in,
// messages out, no I/O), shared by the cycler client and the simulated rig.
//
// Wire facts (drivers/macnet/PROTOCOL.md): requests arrive with no delimiter
// (pymacnet even sends them pretty-printed) and replies end with "\r\n" but
// may span lines, so both ends find where a message ends by matching braces
// outside strings (JsonFramer).

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include <nlohmann/json.hpp>

namespace hilstand::macnet {

using Json = nlohmann::json;

inline constexpr std::size_t kDefaultMaxFrameBytes = 64 * 1024;
// JSON nesting ({ and [) deeper than this is refused: MacNet messages are two
// levels deep, and a bound keeps the parser's stack small on hostile input.
inline constexpr int kMaxNesting = 32;

enum class FrameStatus {
  kGood,      // frame holds one complete message
  kBad,       // bytes were discarded (garbage, oversized); error says what
  kNeedMore,  // feed more bytes
};

struct Frame {
  FrameStatus status = FrameStatus::kNeedMore;
  std::string text;   // the message, when kGood
  std::string error;  // what was wrong, when kBad
};

// Splits a byte stream into JSON objects by brace matching outside strings
// (escapes honoured). One framer for both directions: requests arrive with no
// delimiter (pymacnet even pretty-prints them), and replies, which end with
// "\r\n", may span several lines too (a server that pretty-prints), so a line
// end says nothing about where a message ends. Whitespace between objects
// (the "\r\n" after a reply, a bare "\n" a serial line made of it, blank
// lines) is skipped; bytes before a '{' are garbage, and so is an "object"
// holding a control byte in a string (a line end in an unclosed string) or a
// byte no JSON has outside one, dropped through that byte (a run of garbage up
// to the next message is reported once); an object longer than the limit or nested too deeply is reported
// once and its remaining bytes dropped up to its closing brace, so the buffer
// stays bounded. Scanning is incremental: each byte is examined once.
class JsonFramer {
 public:
  // noun names the messages in errors: "request", "reply".
  explicit JsonFramer(const char* noun, std::size_t max_frame_bytes = kDefaultMaxFrameBytes)
      : noun_(noun), max_frame_bytes_(max_frame_bytes) {}

  void feed(std::string_view bytes) { buffer_.append(bytes); }
  // Call until kNeedMore after each feed.
  Frame next();
  std::size_t buffered_bytes() const { return buffer_.size(); }
  // Forgets everything buffered (a link closed and reopened).
  void clear() {
    buffer_.clear();
    reset_scan();
    in_garbage_ = false;
  }

 private:
  void reset_scan();

  const char* noun_;
  std::size_t max_frame_bytes_;
  std::string buffer_;
  std::size_t scan_pos_ = 0;  // next byte of buffer_ to examine
  std::size_t scanned_total_ = 0;  // bytes of the current object so far (incl. dropped)
  int brace_depth_ = 0;
  int nesting_ = 0;
  bool in_object_ = false;
  bool in_string_ = false;
  bool escape_ = false;
  bool discarding_ = false;  // dropping the rest of an oversized/over-nested object
  bool in_garbage_ = false;  // garbage reported and no message framed since: the same run
};

// Server side: requests.
class RequestFramer : public JsonFramer {
 public:
  explicit RequestFramer(std::size_t max_frame_bytes = kDefaultMaxFrameBytes) : JsonFramer("request", max_frame_bytes) {}
};

// Client side: replies, compact on one line or pretty-printed over several.
class ReplyFramer : public JsonFramer {
 public:
  explicit ReplyFramer(std::size_t max_frame_bytes = kDefaultMaxFrameBytes) : JsonFramer("reply", max_frame_bytes) {}
};

// JSON-RPC 2.0 error codes (jsonrpc.org/specification, section 5.1).
namespace rpc_code {
inline constexpr int kParseError = -32700;
inline constexpr int kInvalidRequest = -32600;
inline constexpr int kMethodNotFound = -32601;
inline constexpr int kInvalidParams = -32602;
inline constexpr int kInternalError = -32603;
}  // namespace rpc_code

struct RpcError {
  int code = rpc_code::kInternalError;
  std::string message;
  Json data;  // null when absent
};

struct Request {
  Json id;  // integer from our client; JSON-RPC also allows strings and null
  std::string method = "MacNet";
  Json params = Json::object();
};

struct Reply {
  Json id;
  std::optional<Json> result;  // exactly one of result and error is set
  std::optional<RpcError> error;
};

// The outcome of parsing one frame: the message, or what was wrong with it.
// id is recovered from a bad message when possible (null otherwise), so a
// server can address its error reply.
template <class T>
struct Parsed {
  std::optional<T> value;
  RpcError error;  // meaningful when !ok()
  Json id;
  bool ok() const { return value.has_value(); }
};

// Compact JSON, no delimiter (what the cycler accepts).
std::string encode_request(const Request& request);
// Compact JSON followed by "\r\n".
std::string encode_reply(const Reply& reply);
std::string encode_reply(Reply&& reply);
std::string encode_result(const Json& id, const Json& result);
std::string encode_error(const Json& id, const RpcError& error);

Parsed<Request> parse_request(std::string_view frame);
Parsed<Reply> parse_reply(std::string_view frame);

// JSON has no NaN or infinity, so a reply holding one (NaN, Infinity, -inf,
// or a number such as 1e999 that overflows a double) does not parse. A client
// that dropped it would report a timeout; instead it can mark each such token
// and parse again: the token becomes the string kNonFiniteMarker + its text
// (e.g. "\u0001non-finite NaN"), so the reader of that field can say which
// reading was not a number. nullopt when the text holds no such token outside
// strings.
inline constexpr std::string_view kNonFiniteMarker = "\x01non-finite ";
std::optional<std::string> mark_non_finite_numbers(std::string_view text);

// An integer field as servers write it: an integer, or a float that is exactly
// one (2.0 for Stat 2; some servers write every number as a float). nullopt
// for anything else (2.5, a string, null).
std::optional<std::int64_t> integer_value(const Json& j);

// A MacNet function address: FClass, FNum and (when the function has one) the
// 0-based channel.
struct Function {
  int fclass = 0;
  int fnum = 0;
  std::optional<int> chan;
};

// params = {"FClass":..,"FNum":..,"Chan":..} plus extra fields.
Json macnet_params(int fclass, int fnum, std::optional<int> chan = std::nullopt,
                   const Json& extra = Json::object());
// Reads FClass/FNum/Chan from request params (or a result object); the error
// names the missing or ill-typed key (code kInvalidParams).
Parsed<Function> parse_function(const Json& params);

}  // namespace hilstand::macnet
