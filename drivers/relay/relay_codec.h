#pragma once
// The common serial relay-board framing (LCUS-type USB/RS-232 relay boards,
// 9600 8N1): four bytes per command,
//   0xA0, channel (1-based), state (0x00 open, 0x01 closed), checksum
// with checksum = (0xA0 + channel + state) & 0xFF. Pure: no I/O.

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

namespace hilstand::relay {

inline constexpr std::uint8_t kStartByte = 0xA0;
inline constexpr std::size_t kFrameBytes = 4;
inline constexpr int kMaxChannel = 255;

struct RelayCommand {
  int channel = 1;  // 1-based, 1..255
  bool closed = false;
  bool operator==(const RelayCommand&) const = default;
};

std::uint8_t relay_checksum(std::uint8_t channel, std::uint8_t state);

// Four bytes. Throws std::invalid_argument for a channel outside 1..255
// (a programming error: the bank configuration is validated on load).
std::string encode_relay_command(RelayCommand command);

// Splits a byte stream into commands. A frame is taken only when it starts with
// 0xA0, its channel is >= 1, its state is 0 or 1 and its checksum matches;
// otherwise one byte is dropped and the search resumes at the next 0xA0, so
// the decoder resynchronises after garbage or a lost byte.
class RelayDecoder {
 public:
  void feed(std::string_view bytes) { buffer_.append(bytes); }
  // Call until nullopt after each feed.
  std::optional<RelayCommand> next();
  std::size_t discarded_bytes() const { return discarded_bytes_; }
  std::size_t bad_frames() const { return bad_frames_; }  // 0xA0 seen, frame rejected
  std::size_t buffered_bytes() const { return buffer_.size(); }

 private:
  std::string buffer_;
  std::size_t discarded_bytes_ = 0;
  std::size_t bad_frames_ = 0;
};

}  // namespace hilstand::relay
