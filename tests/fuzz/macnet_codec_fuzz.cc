// libFuzzer target for the MacNet codec: both framers fed in fuzzer-chosen
// chunks, every frame parsed, every parsed message re-encoded and re-parsed.
// Besides crashes and sanitizer reports, it traps when an invariant breaks.

#include <cstddef>
#include <cstdint>
#include <string_view>

#include "macnet/codec.h"

namespace {

using namespace hilstand::macnet;

constexpr std::size_t kMax = 512;

void check(bool ok) {
  if (!ok) __builtin_trap();
}

void requests(std::string_view data, std::size_t chunk) {
  RequestFramer framer(kMax);
  for (std::size_t at = 0; at < data.size(); at += chunk) {
    framer.feed(data.substr(at, chunk));
    for (Frame f = framer.next(); f.status != FrameStatus::kNeedMore; f = framer.next()) {
      if (f.status == FrameStatus::kBad) {
        check(!f.error.empty());
        continue;
      }
      check(!f.text.empty() && f.text.front() == '{' && f.text.back() == '}' && f.text.size() <= kMax);
      Parsed<Request> p = parse_request(f.text);
      if (!p.ok()) {
        check(!p.error.message.empty());
        (void)encode_error(p.id, p.error);
        continue;
      }
      (void)parse_function(p.value->params);
      const std::string again = encode_request(*p.value);
      RequestFramer reframe(again.size() + 1);
      reframe.feed(again);
      Frame g = reframe.next();
      check(g.status == FrameStatus::kGood && g.text == again);
      check(parse_request(again).ok());
    }
    check(framer.buffered_bytes() <= kMax);  // memory stays bounded
  }
}

void replies(std::string_view data, std::size_t chunk) {
  ReplyFramer framer(kMax);
  for (std::size_t at = 0; at < data.size(); at += chunk) {
    framer.feed(data.substr(at, chunk));
    for (Frame f = framer.next(); f.status != FrameStatus::kNeedMore; f = framer.next()) {
      if (f.status == FrameStatus::kBad) continue;
      check(!f.text.empty() && f.text.front() == '{' && f.text.back() == '}' && f.text.size() <= kMax);
      Parsed<Reply> p = parse_reply(f.text);
      if (!p.ok()) continue;
      const std::string again = encode_reply(*p.value);
      check(again.size() >= 2 && again.substr(again.size() - 2) == "\r\n");
      check(parse_reply(std::string_view(again).substr(0, again.size() - 2)).ok());
    }
    check(framer.buffered_bytes() <= kMax);
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* bytes, std::size_t size) {
  if (size == 0) return 0;
  const std::size_t chunk = 1 + bytes[0] % 64;
  const std::string_view data(reinterpret_cast<const char*>(bytes) + 1, size - 1);
  requests(data, chunk);
  replies(data, chunk);
  return 0;
}
