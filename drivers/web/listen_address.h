#pragma once
// Where the live view listens: `[HOST:]PORT` as given to --serve.

#include <optional>
#include <string>
#include <string_view>

namespace hilstand::web {

struct ListenAddress {
  std::string host = "127.0.0.1";  // an IP address (IPv6 without brackets)
  unsigned short port = 0;         // 0: any free port
  bool loopback() const;           // 127.0.0.0/8 or ::1
};

// "8080", "127.0.0.1:8080", "localhost:8080", "[::1]:8080", "0.0.0.0:8080".
// Without a host: loopback. A host must be an IP address or "localhost".
// nullopt with `error` saying what is wrong and what to write instead.
std::optional<ListenAddress> parse_listen_address(std::string_view text, std::string& error);

}  // namespace hilstand::web
