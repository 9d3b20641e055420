#include "web/token.h"

#include <openssl/crypto.h>
#include <openssl/rand.h>

#include <algorithm>
#include <array>
#include <stdexcept>

namespace hilstand::web {

std::string make_token() {
  std::array<unsigned char, 16> bytes{};
  if (RAND_bytes(bytes.data(), static_cast<int>(bytes.size())) != 1) {
    throw std::runtime_error("could not draw a random token (OpenSSL RAND_bytes failed)");
  }
  static constexpr char kHex[] = "0123456789abcdef";
  std::string out;
  for (unsigned char b : bytes) {
    out.push_back(kHex[b >> 4]);
    out.push_back(kHex[b & 15]);
  }
  return out;
}

bool token_matches(std::string_view given, std::string_view expected) {
  if (expected.empty()) return false;
  // Compared over the expected length whatever the given one, so the time
  // says nothing about the token's bytes (only that the lengths differ).
  std::string padded(expected.size(), '\0');
  padded.replace(0, std::min(given.size(), expected.size()), given.substr(0, expected.size()));
  const bool same = CRYPTO_memcmp(padded.data(), expected.data(), expected.size()) == 0;
  return same && given.size() == expected.size();
}

}  // namespace hilstand::web
