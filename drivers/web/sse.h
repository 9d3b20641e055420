#pragma once
// Server-Sent Events (the WHATWG HTML standard, "Server-sent events"): the
// frames the live view writes, and a parser for the clients in tests and
// benchmarks. Pure functions and a parser that does no I/O.

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace hilstand::web {

// One event: "event: NAME\n" then one "data: " line per line of `data`, then
// a blank line. `name` must be one line without ':' (an invalid name throws
// std::invalid_argument: it is the program's, never the user's).
std::string sse_frame(std::string_view name, std::string_view data);
// A comment line (": text\n\n"), which clients ignore: keeps idle connections alive.
std::string sse_comment(std::string_view text);

struct SseEvent {
  std::string name = "message";  // "message" when the frame named none
  std::string data;              // the data lines joined with '\n'
};

// Reads an event stream as it arrives, in pieces of any size (CR, LF and CRLF
// line ends, comments, fields without a value), as a browser does.
class SseParser {
 public:
  // The events completed by `bytes`, in order.
  std::vector<SseEvent> feed(std::string_view bytes);

 private:
  void line(std::string_view l, std::vector<SseEvent>& out);

  std::string pending_;  // a line not yet ended
  bool after_cr_ = false;
  std::string name_, data_;
  bool has_data_ = false;
};

}  // namespace hilstand::web
