// libFuzzer target for the relay-board decoder: the byte stream fed in
// fuzzer-chosen chunks; every byte is accounted for (a command, discarded, or
// waiting), the buffer stays under one frame, and every command re-encodes to
// a frame that decodes to itself.

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "fuzz_support.h"
#include "relay/relay_codec.h"

using namespace hilstand;
using namespace hilstand::relay;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* bytes, std::size_t size) {
  if (size == 0) return 0;
  const std::size_t chunk = 1 + bytes[0] % 16;
  const std::string_view data(reinterpret_cast<const char*>(bytes) + 1, size - 1);
  RelayDecoder decoder;
  std::size_t commands = 0;
  for (std::size_t at = 0; at < data.size(); at += chunk) {
    decoder.feed(data.substr(at, chunk));
    for (auto c = decoder.next(); c; c = decoder.next()) {
      ++commands;
      fuzz::check(c->channel >= 1 && c->channel <= kMaxChannel);
      const std::string frame = encode_relay_command(*c);
      fuzz::check(frame.size() == kFrameBytes);
      RelayDecoder again;
      again.feed(frame);
      const auto back = again.next();
      fuzz::check(back && *back == *c && !again.next() && again.buffered_bytes() == 0);
    }
    fuzz::check(decoder.buffered_bytes() < kFrameBytes);  // memory stays bounded
    const std::size_t fed = std::min(data.size(), at + chunk);
    fuzz::check(commands * kFrameBytes + decoder.discarded_bytes() + decoder.buffered_bytes() == fed);
  }
  return 0;
}
