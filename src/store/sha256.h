#pragma once
// SHA-256 of the experiment and campaign files stored with each run (SQLite
// 3.40 has no sha256() built in), computed by OpenSSL's libcrypto.

#include <string>
#include <string_view>

namespace hilstand::store {

// The digest of `data` as 64 lowercase hex digits, as `sha256sum` prints it.
std::string sha256_hex(std::string_view data);

}  // namespace hilstand::store
