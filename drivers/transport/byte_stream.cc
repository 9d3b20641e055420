#include "transport/byte_stream.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <thread>

#include <fmt/format.h>

#include "common/error.h"

namespace hilstand::transport {
namespace {

constexpr const char* kForms =
    "expected tcp://HOST:PORT or serial:///dev/DEVICE?baud=N&parity=none|odd|even&stop=1|1.5|2"
    "&flow=none|software|hardware&bits=5..8";

[[noreturn]] void fail(std::string_view uri, const std::string& what) {
  throw InputError(fmt::format("device URI '{}': {}; {}", excerpt(uri, 200), what, kForms));
}

bool parse_unsigned(std::string_view text, unsigned long& value) {
  if (text.empty()) return false;
  auto [ptr, ec] = std::from_chars(text.data(), text.data() + text.size(), value);
  return ec == std::errc() && ptr == text.data() + text.size();
}

TcpAddress parse_tcp(std::string_view uri, std::string_view rest) {
  if (rest.find_first_of("/?#") != std::string_view::npos) fail(uri, "a tcp URI has no path or query");
  std::string_view host;
  std::string_view port;
  if (!rest.empty() && rest.front() == '[') {  // [IPv6]:port
    const auto close = rest.find(']');
    if (close == std::string_view::npos) fail(uri, "'[' of an IPv6 address is not closed");
    host = rest.substr(1, close - 1);
    if (close + 1 >= rest.size() || rest[close + 1] != ':') fail(uri, "missing ':PORT' after the host");
    port = rest.substr(close + 2);
  } else {
    const auto colon = rest.rfind(':');
    if (colon == std::string_view::npos) fail(uri, "missing ':PORT' after the host");
    host = rest.substr(0, colon);
    port = rest.substr(colon + 1);
  }
  if (host.empty()) fail(uri, "missing host");
  unsigned long p = 0;
  if (!parse_unsigned(port, p) || p == 0 || p > 65535) {
    fail(uri, fmt::format("port '{}' is not a number in 1..65535", excerpt(port)));
  }
  return {std::string(host), static_cast<std::uint16_t>(p)};
}

SerialSettings parse_serial(std::string_view uri, std::string_view rest, SerialSettings s) {
  const auto q = rest.find('?');
  const std::string_view path = rest.substr(0, q);
  if (path.empty() || path.front() != '/') {
    fail(uri, "a serial URI needs an absolute device path after 'serial://' (three slashes: serial:///dev/ttyUSB0)");
  }
  if (path.size() == 1) fail(uri, "missing device path");
  s.device = std::string(path);
  if (q == std::string_view::npos) return s;
  std::string_view query = rest.substr(q + 1);
  while (!query.empty()) {
    const auto amp = query.find('&');
    const std::string_view pair = query.substr(0, amp);
    query = amp == std::string_view::npos ? std::string_view() : query.substr(amp + 1);
    if (pair.empty()) continue;
    const auto eq = pair.find('=');
    if (eq == std::string_view::npos) fail(uri, fmt::format("query item '{}' is not KEY=VALUE", excerpt(pair)));
    const std::string_view key = pair.substr(0, eq);
    const std::string_view value = pair.substr(eq + 1);
    unsigned long n = 0;
    if (key == "baud") {
      if (!parse_unsigned(value, n) || n == 0 || n > 4000000) {
        fail(uri, fmt::format("baud '{}' is not a positive number (e.g. 9600, 115200)", excerpt(value)));
      }
      s.baud = static_cast<unsigned>(n);
    } else if (key == "parity") {
      if (value == "none") s.parity = Parity::kNone;
      else if (value == "odd") s.parity = Parity::kOdd;
      else if (value == "even") s.parity = Parity::kEven;
      else fail(uri, fmt::format("parity '{}' is not none, odd or even", excerpt(value)));
    } else if (key == "stop") {
      if (value == "1") s.stop_bits = StopBits::kOne;
      else if (value == "1.5") s.stop_bits = StopBits::kOnePointFive;
      else if (value == "2") s.stop_bits = StopBits::kTwo;
      else fail(uri, fmt::format("stop '{}' is not 1, 1.5 or 2", excerpt(value)));
    } else if (key == "flow") {
      if (value == "none") s.flow = FlowControl::kNone;
      else if (value == "software") s.flow = FlowControl::kSoftware;
      else if (value == "hardware") s.flow = FlowControl::kHardware;
      else fail(uri, fmt::format("flow '{}' is not none, software or hardware", excerpt(value)));
    } else if (key == "bits") {
      if (!parse_unsigned(value, n) || n < 5 || n > 8) fail(uri, fmt::format("bits '{}' is not 5..8", excerpt(value)));
      s.character_size = static_cast<unsigned>(n);
    } else {
      fail(uri, fmt::format("unknown query key '{}' (known: baud, parity, stop, flow, bits)", excerpt(key)));
    }
  }
  return s;
}

}  // namespace

const char* to_string(IoStatus status) {
  switch (status) {
    case IoStatus::kOk: return "ok";
    case IoStatus::kTimeout: return "timeout";
    case IoStatus::kClosed: return "closed";
    case IoStatus::kError: return "error";
    case IoStatus::kNotOpen: return "not open";
  }
  return "?";
}

LinkUri parse_link_uri(std::string_view uri, const SerialSettings& serial_defaults) {
  LinkUri out;
  out.text = std::string(uri);
  const auto sep = uri.find("://");
  if (sep == std::string_view::npos) fail(uri, "missing scheme ('tcp://' or 'serial://')");
  const std::string_view scheme = uri.substr(0, sep);
  const std::string_view rest = uri.substr(sep + 3);
  if (scheme == "tcp") {
    out.kind = LinkUri::Kind::kTcp;
    out.tcp = parse_tcp(uri, rest);
  } else if (scheme == "serial") {
    out.kind = LinkUri::Kind::kSerial;
    out.serial = parse_serial(uri, rest, serial_defaults);
  } else {
    fail(uri, fmt::format("unknown scheme '{}'", excerpt(scheme)));
  }
  return out;
}

std::unique_ptr<ByteStream> make_stream(std::string_view uri, const SerialSettings& serial_defaults) {
  return make_stream(parse_link_uri(uri, serial_defaults));
}

Sleeper real_sleeper() {
  return [](Timeout t) { std::this_thread::sleep_for(t); };
}

Timeout backoff_wait(const BackoffPolicy& policy, int failed_attempts) {
  const double ms = static_cast<double>(policy.first_wait.count()) * std::pow(policy.factor, failed_attempts - 1);
  const double capped = std::min(ms, static_cast<double>(policy.max_wait.count()));
  return Timeout(static_cast<Timeout::rep>(capped));
}

IoResult connect_with_backoff(ByteStream& stream, const BackoffPolicy& policy, const Sleeper& sleep,
                              const std::function<void(const ConnectAttempt&)>& on_attempt) {
  IoResult last{IoStatus::kNotOpen, 0, fmt::format("{}: no connection attempt made (max_attempts < 1)", stream.uri())};
  for (int attempt = 1; attempt <= policy.max_attempts; ++attempt) {
    last = stream.connect(policy.connect_timeout);
    const bool retry = !last.ok() && attempt < policy.max_attempts;
    const Timeout wait = retry ? backoff_wait(policy, attempt) : Timeout(0);
    if (on_attempt) on_attempt({attempt, last, wait});
    if (last.ok()) return last;
    if (retry && sleep) sleep(wait);
  }
  return last;
}

}  // namespace hilstand::transport
