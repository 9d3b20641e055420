#pragma once
// The live view's access token: what the Stop button must present, and on a
// non-loopback address every request.

#include <string>
#include <string_view>

namespace hilstand::web {

// 128 random bits from OpenSSL's RAND_bytes (the kernel's CSPRNG), as 32
// lower-case hex digits. Throws std::runtime_error when no randomness is available.
std::string make_token();

// Whether `given` is `expected`, in time that does not depend on where they
// differ (CRYPTO_memcmp), so the token cannot be guessed a byte at a time.
// An empty `expected` matches nothing.
bool token_matches(std::string_view given, std::string_view expected);

}  // namespace hilstand::web
