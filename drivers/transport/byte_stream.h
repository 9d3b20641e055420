#pragma once
// A byte stream to a device (TCP or serial line), addressed by URI. Every
// operation takes a timeout and returns an IoResult; none throws for an I/O
// failure and none blocks past its timeout. When an operation times out or
// fails, the stream is closed, so the link is always in a known state: a later
// call either reconnects or reports kNotOpen.

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <string_view>
#include <vector>

namespace hilstand::transport {

using Timeout = std::chrono::milliseconds;

enum class IoStatus {
  kOk,
  kTimeout,  // the deadline passed; the stream was closed to cancel the operation
  kClosed,   // the peer closed the link (end of file, reset, pseudo-terminal hung up)
  kError,    // any other failure (refused, no such device, bad settings)
  kNotOpen,  // called on a stream that is not connected
};

const char* to_string(IoStatus status);

struct IoResult {
  IoStatus status = IoStatus::kOk;
  std::size_t bytes = 0;  // bytes written or read
  std::string message;    // names the device URI and what happened
  bool ok() const { return status == IoStatus::kOk; }
};

// --- Addresses ---------------------------------------------------------------

enum class Parity { kNone, kOdd, kEven };
enum class StopBits { kOne, kOnePointFive, kTwo };
enum class FlowControl { kNone, kSoftware, kHardware };

struct TcpAddress {
  std::string host;
  std::uint16_t port = 0;
};

struct SerialSettings {
  std::string device;  // e.g. /dev/ttyUSB0
  unsigned baud = 9600;
  Parity parity = Parity::kNone;
  StopBits stop_bits = StopBits::kOne;
  FlowControl flow = FlowControl::kNone;
  unsigned character_size = 8;  // 5..8
};

struct LinkUri {
  enum class Kind { kTcp, kSerial };
  Kind kind = Kind::kTcp;
  std::string text;  // the URI as written, for messages
  TcpAddress tcp;
  SerialSettings serial;
};

// tcp://HOST:PORT  or  serial:///dev/DEVICE?baud=N&parity=none|odd|even&stop=1|1.5|2
//                                          &flow=none|software|hardware&bits=5..8
// Serial keys left out take their value from serial_defaults (a relay board
// defaults to 9600 8N1, a cycler gateway to whatever the caller passes).
// Throws InputError naming the URI and what is wrong with it.
LinkUri parse_link_uri(std::string_view uri, const SerialSettings& serial_defaults = {});

// --- Streams -----------------------------------------------------------------

class ByteStream {
 public:
  virtual ~ByteStream() = default;
  ByteStream() = default;
  ByteStream(const ByteStream&) = delete;
  ByteStream& operator=(const ByteStream&) = delete;

  // Opens the link (a no-op returning kOk when already open).
  virtual IoResult connect(Timeout timeout) = 0;
  // Writes all of bytes, or fails.
  virtual IoResult write(std::string_view bytes, Timeout timeout) = 0;
  // Appends whatever arrives (at least one byte) to out.
  virtual IoResult read_some(std::string& out, Timeout timeout) = 0;
  virtual void close() = 0;
  virtual bool is_open() const = 0;
  // Whether the peer is known to have closed an open link (TCP: its FIN is
  // waiting, nothing else is), without reading or waiting. A server that closes
  // idle connections is found this way before a request is written into it.
  // False when it cannot be told (a serial line).
  virtual bool peer_closed() { return false; }
  virtual const std::string& uri() const = 0;
};

// A stream for the URI, not yet connected.
std::unique_ptr<ByteStream> make_stream(const LinkUri& uri);
std::unique_ptr<ByteStream> make_stream(std::string_view uri, const SerialSettings& serial_defaults = {});

// --- Reconnecting --------------------------------------------------------------

struct BackoffPolicy {
  int max_attempts = 5;
  Timeout first_wait{100};  // wait after the first failure
  Timeout max_wait{5000};
  double factor = 2.0;
  Timeout connect_timeout{1000};  // per attempt
};

struct ConnectAttempt {
  int attempt = 0;  // 1-based
  IoResult result;
  Timeout wait_before_next{0};  // 0 after the last attempt or a success
};

// Waits between attempts. Injected so that tests and virtual-time runs do not
// sleep; real_sleeper() sleeps the calling thread.
using Sleeper = std::function<void(Timeout)>;
Sleeper real_sleeper();

// Waits before attempt n+1 (n >= 1): min(first_wait * factor^(n-1), max_wait).
Timeout backoff_wait(const BackoffPolicy& policy, int failed_attempts);

// Tries to connect up to policy.max_attempts times, reporting each attempt.
// Returns the last attempt's result.
IoResult connect_with_backoff(ByteStream& stream, const BackoffPolicy& policy, const Sleeper& sleep,
                              const std::function<void(const ConnectAttempt&)>& on_attempt = {});

}  // namespace hilstand::transport
