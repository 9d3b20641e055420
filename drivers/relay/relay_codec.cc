#include "relay/relay_codec.h"

#include <stdexcept>

#include <fmt/format.h>

namespace hilstand::relay {

std::uint8_t relay_checksum(std::uint8_t channel, std::uint8_t state) {
  return static_cast<std::uint8_t>((kStartByte + channel + state) & 0xFF);
}

std::string encode_relay_command(RelayCommand command) {
  if (command.channel < 1 || command.channel > kMaxChannel) {
    throw std::invalid_argument(fmt::format("relay channel {} outside 1..{}", command.channel, kMaxChannel));
  }
  const auto ch = static_cast<std::uint8_t>(command.channel);
  const std::uint8_t state = command.closed ? 1 : 0;
  std::string out(kFrameBytes, '\0');
  out[0] = static_cast<char>(kStartByte);
  out[1] = static_cast<char>(ch);
  out[2] = static_cast<char>(state);
  out[3] = static_cast<char>(relay_checksum(ch, state));
  return out;
}

std::optional<RelayCommand> RelayDecoder::next() {
  std::size_t pos = 0;
  std::optional<RelayCommand> found;
  while (pos < buffer_.size()) {
    if (static_cast<std::uint8_t>(buffer_[pos]) != kStartByte) {
      ++pos;
      ++discarded_bytes_;
      continue;
    }
    if (buffer_.size() - pos < kFrameBytes) break;  // need more
    const auto ch = static_cast<std::uint8_t>(buffer_[pos + 1]);
    const auto state = static_cast<std::uint8_t>(buffer_[pos + 2]);
    const auto sum = static_cast<std::uint8_t>(buffer_[pos + 3]);
    if (ch >= 1 && state <= 1 && sum == relay_checksum(ch, state)) {
      found = RelayCommand{ch, state == 1};
      pos += kFrameBytes;
      break;
    }
    ++bad_frames_;
    ++discarded_bytes_;
    ++pos;
  }
  buffer_.erase(0, pos);
  return found;
}

}  // namespace hilstand::relay
