#include "relay/relay_codec.h"

#include <gtest/gtest.h>

#include <stdexcept>
#include <vector>

namespace hilstand::relay {
namespace {

std::string bytes(std::initializer_list<int> b) {
  std::string s;
  for (int v : b) s.push_back(static_cast<char>(v));
  return s;
}

// Joins with append: GCC 12 gives a false -Wrestrict on operator+ of temporaries.
std::string join(std::initializer_list<std::string> parts) {
  std::string s;
  for (const auto& p : parts) s.append(p);
  return s;
}

std::vector<RelayCommand> drain(RelayDecoder& d) {
  std::vector<RelayCommand> out;
  while (auto c = d.next()) out.push_back(*c);
  return out;
}

TEST(RelayCodec, EncodesTheBoardsFourByteFrame) {
  EXPECT_EQ(encode_relay_command({1, true}), bytes({0xA0, 0x01, 0x01, 0xA2}));
  EXPECT_EQ(encode_relay_command({1, false}), bytes({0xA0, 0x01, 0x00, 0xA1}));
  EXPECT_EQ(encode_relay_command({2, true}), bytes({0xA0, 0x02, 0x01, 0xA3}));
  // The checksum wraps modulo 256.
  EXPECT_EQ(encode_relay_command({0x60, true}), bytes({0xA0, 0x60, 0x01, 0x01}));
}

TEST(RelayCodec, RefusesChannelsOutsideOneTo255) {
  EXPECT_THROW(encode_relay_command({0, true}), std::invalid_argument);
  EXPECT_THROW(encode_relay_command({256, true}), std::invalid_argument);
}

TEST(RelayCodec, DecodesMergedAndSplitFrames) {
  RelayDecoder d;
  const std::string stream = join({encode_relay_command({3, true}), encode_relay_command({4, false})});
  d.feed(stream.substr(0, 5));
  auto first = drain(d);
  ASSERT_EQ(first.size(), 1u);
  EXPECT_EQ(first[0], (RelayCommand{3, true}));
  d.feed(stream.substr(5));
  auto second = drain(d);
  ASSERT_EQ(second.size(), 1u);
  EXPECT_EQ(second[0], (RelayCommand{4, false}));
  EXPECT_EQ(d.discarded_bytes(), 0u);
}

TEST(RelayCodec, ResynchronisesAfterGarbageAndABadChecksum) {
  RelayDecoder d;
  // Garbage, a frame with a wrong checksum whose bytes contain 0xA0, then a good frame.
  d.feed(join({bytes({0x00, 0x55}), bytes({0xA0, 0x02, 0x01, 0xA0}), encode_relay_command({5, true})}));
  auto got = drain(d);
  ASSERT_EQ(got.size(), 1u);
  EXPECT_EQ(got[0], (RelayCommand{5, true}));
  EXPECT_EQ(d.discarded_bytes(), 6u);
  EXPECT_GE(d.bad_frames(), 1u);
  EXPECT_EQ(d.buffered_bytes(), 0u);
}

TEST(RelayCodec, RejectsChannelZeroAndUnknownStates) {
  RelayDecoder d;
  d.feed(join({bytes({0xA0, 0x00, 0x01, 0xA1}), bytes({0xA0, 0x01, 0x02, 0xA3})}));
  EXPECT_TRUE(drain(d).empty());
  EXPECT_EQ(d.bad_frames(), 2u);
}

}  // namespace
}  // namespace hilstand::relay
