#pragma once
// SHA-256 (FIPS 180-4), for the hash of the experiment file stored with each
// run: SQLite 3.40 has no sha256() built in, and a hash this small is not worth
// another library dependency.

#include <string>
#include <string_view>

namespace hilstand::store {

// The digest of `data` as 64 lowercase hex digits, as `sha256sum` prints it.
std::string sha256_hex(std::string_view data);

}  // namespace hilstand::store
