#include "web/listen_address.h"

#include <boost/asio/ip/address.hpp>
#include <fmt/format.h>

#include <charconv>

namespace hilstand::web {

bool ListenAddress::loopback() const {
  boost::system::error_code ec;
  const auto a = boost::asio::ip::make_address(host, ec);
  return !ec && a.is_loopback();
}

std::optional<ListenAddress> parse_listen_address(std::string_view text, std::string& error) {
  const std::string hint = "write [HOST:]PORT, e.g. 8080, 127.0.0.1:8080 or [::1]:8080";
  ListenAddress out;
  std::string_view port = text;
  if (!text.empty() && text.front() == '[') {
    const auto close = text.find(']');
    if (close == std::string_view::npos || close + 1 >= text.size() || text[close + 1] != ':') {
      error = fmt::format("'{}': an IPv6 address needs its brackets and a port; {}", text, hint);
      return std::nullopt;
    }
    out.host = std::string(text.substr(1, close - 1));
    port = text.substr(close + 2);
  } else if (const auto colon = text.rfind(':'); colon != std::string_view::npos) {
    out.host = std::string(text.substr(0, colon));
    port = text.substr(colon + 1);
    if (out.host.find(':') != std::string::npos) {
      error = fmt::format("'{}': put an IPv6 address in brackets; {}", text, hint);
      return std::nullopt;
    }
  }
  if (out.host == "localhost") out.host = "127.0.0.1";
  unsigned value = 0;
  const auto [end, ec] = std::from_chars(port.data(), port.data() + port.size(), value);
  if (port.empty() || ec != std::errc() || end != port.data() + port.size() || value > 65535) {
    error = fmt::format("'{}': the port must be a number from 0 to 65535 (0: any free port); {}", text, hint);
    return std::nullopt;
  }
  out.port = static_cast<unsigned short>(value);
  boost::system::error_code bad;
  boost::asio::ip::make_address(out.host, bad);
  if (out.host.empty() || bad) {
    error = fmt::format("'{}': '{}' is not an IP address (or localhost); {}", text, out.host, hint);
    return std::nullopt;
  }
  return out;
}

}  // namespace hilstand::web
