#pragma once
// Random (version 4) UUIDs for runs and campaigns (RFC 9562, section 5.4),
// from OpenSSL's RAND_bytes: what identifies a run across databases.

#include <string>
#include <string_view>

namespace hilstand::store {

// Lower-case canonical text, 8-4-4-4-12 hex digits. Throws StoreError when the generator fails.
std::string new_uuid_v4();

// Whether `s` is a UUID in that lower-case canonical text.
bool is_canonical_uuid(std::string_view s);

}  // namespace hilstand::store
