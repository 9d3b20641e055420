#pragma once
// MacNet JSON-RPC client for a Maccor cycler (or hilstand-sim), over any
// ByteStream (TCP to port 57570, or a serial line). One caller at a time (one
// queue per device link); a call sends one request, or a batch of them
// pipelined (the *_many calls: all written at once, replies matched by id).
//
// Every call is bounded by options.reply_timeout and returns a CallResult; no
// call throws for an I/O failure, a JSON-RPC error or a rejected command.
// Replies are matched by id: a reply whose id is not the one awaited (a late
// answer to a request that timed out, or a duplicate) is dropped and counted.
// Some MacNet servers answer with an id of their own: with exactly one request
// in flight (always, here), a reply whose id is none of our recent ones and
// whose FClass, FNum and Chan echo that request is taken as its answer and
// counted (foreign_id_replies_accepted). With several in flight only the id
// could tell them apart, so matching would be strict again (accepts_foreign_id).

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "macnet/codec.h"
#include "macnet/records.h"
#include "transport/byte_stream.h"

namespace hilstand::macnet {

using TimePoint = std::chrono::steady_clock::time_point;
// The clock the (6,8) throttle is measured on. Injected so a virtual-time run
// can advance it; a real run passes steady_clock::now.
using NowFn = std::function<TimePoint()>;

struct ClientOptions {
  transport::Timeout reply_timeout{1000};
  // MacNet requires at least 100 ms (10 ticks) between (6,8) commands.
  std::chrono::milliseconds min_set_point_interval{100};
  std::size_t max_reply_bytes = kDefaultMaxFrameBytes;
  // When the link is down, a call first reconnects with this policy.
  transport::BackoffPolicy reconnect;
  transport::Sleeper sleep = transport::real_sleeper();
  std::function<void(const transport::ConnectAttempt&)> on_connect_attempt;
  // A connection the cycler has closed is found before a request is written.
  // Closed after the link had been idle at least this long, it is a server
  // that closes idle links: reconnected, and the request sent on the new link.
  // Closed sooner (a link in use, as a run's at 10 Hz), it is a lost link: the
  // call fails kLinkDown, so that its user sees the loss (a run opens its
  // relays and ends or resumes), and the next call reconnects. 0: always the first.
  std::chrono::milliseconds closed_in_use_within{0};
};

enum class CallStatus {
  kOk,
  kTimeout,     // no matching reply in time; the link was closed
  kLinkDown,    // could not connect, or the link failed during the call
  kRpcError,    // the cycler answered with a JSON-RPC error object
  kBadReply,    // the matching reply lacked a field or had the wrong type
  kRejected,    // Result != 0 (see result_code)
  kTooFast,     // (6,8) Result 3: sent within 100 ms of the last; recoverable
  kThrottled,   // refused locally: the last (6,8) was less than 100 ms ago; nothing sent
};

const char* to_string(CallStatus status);

template <class T>
struct CallResult {
  CallStatus status = CallStatus::kOk;
  std::string message;  // names the device URI and function when not ok
  std::optional<RpcError> rpc_error;
  int result_code = 0;  // MacNet "Result" for functions that return one
  T value{};            // meaningful when ok()
  bool ok() const { return status == CallStatus::kOk; }
};

// What the client counts, for the run record and the operator.
struct ClientCounters {
  std::uint64_t requests_sent = 0;
  std::uint64_t replies_matched = 0;
  std::uint64_t stale_replies_dropped = 0;   // parseable, but not the id awaited
  // Not our id, but FClass/FNum/Chan echo the one request outstanding (a server
  // that does not echo ids); taken as its reply.
  std::uint64_t foreign_id_replies_accepted = 0;
  std::uint64_t bad_frames_dropped = 0;      // unparseable or oversized
  std::uint64_t timeouts = 0;
  std::uint64_t rpc_errors = 0;
  std::uint64_t too_fast_rejections = 0;     // (6,8) Result 3
  std::uint64_t throttled_locally = 0;       // (6,8) refused before sending
  // The cycler had closed the connection (a server that closes idle links):
  // found before a request was written, and reconnected (counted in reconnects too).
  std::uint64_t closed_by_peer = 0;
  std::uint64_t reconnects = 0;              // successful connects after the first
  std::uint64_t connect_failures = 0;        // failed attempts
};

// Whether a reply carrying an id that is not `awaited` may still answer the
// request `params`: only with exactly one request in flight, when the id is none
// of `recent_ids` (ours, so an earlier request's late answer), and when the
// reply is a result whose FClass, FNum and Chan equal the request's (an error
// object echoes none of them, so it is never taken).
bool accepts_foreign_id(const Reply& reply, const Json& params, std::size_t in_flight,
                        const std::vector<std::int64_t>& recent_ids);

class MacNetClient {
 public:
  MacNetClient(std::unique_ptr<transport::ByteStream> stream, NowFn now, ClientOptions options = {});
  MacNetClient(const MacNetClient&) = delete;
  MacNetClient& operator=(const MacNetClient&) = delete;

  // Connects (with the reconnect policy). Calls also connect on demand.
  transport::IoResult connect();
  void close();
  bool is_open() const { return stream_->is_open(); }
  const std::string& uri() const { return stream_->uri(); }

  CallResult<SystemInfo> system_info();                    // (1,2)
  CallResult<ChannelReadings> channel_readings(int chan);  // (4,7)
  CallResult<AuxReadings> aux_readings(int chan);          // (4,4)
  CallResult<int> suspend(int chan);                       // (6,3); value = Result
  CallResult<int> resume(int chan);                        // (6,4)
  CallResult<int> reset(int chan);                         // (6,5)
  CallResult<int> start_direct_mode(int chan, const DirectModeStart& start);  // (6,7)
  // (6,8). Refused locally (kThrottled, nothing sent) when less than
  // min_set_point_interval has passed on the injected clock since the last
  // (6,8) sent on this channel; next_set_point_time() says when it may go.
  CallResult<int> set_direct_output(int chan, const SetPoint& set_point);
  TimePoint next_set_point_time(int chan) const;
  CallResult<SafetyLimits> set_safety_limits(int chan, const SafetyLimits& limits);  // (6,10)

  // Pipelined: every request written at once, the replies matched by id in
  // whatever order they come, within one reply_timeout for the whole batch.
  // One entry per request, in request order. With several in flight only the
  // id matches a reply (no foreign ids); a link that has answered with a
  // foreign id is sent its batches one request at a time.
  // (4,7) and (4,4) of one channel in one batch: a tick's reading in one round trip.
  std::pair<CallResult<ChannelReadings>, CallResult<AuxReadings>> readings_and_aux(int chan);
  // (4,7) and (4,4) of every channel in one batch: a tick's readings of many channels in one round trip.
  std::vector<std::pair<CallResult<ChannelReadings>, CallResult<AuxReadings>>> readings_and_aux_many(
      const std::vector<int>& chans);
  std::vector<CallResult<ChannelReadings>> channel_readings_many(const std::vector<int>& chans);  // (4,7) each
  std::vector<CallResult<AuxReadings>> aux_readings_many(const std::vector<int>& chans);          // (4,4) each
  std::vector<CallResult<int>> set_direct_output_many(const std::vector<std::pair<int, SetPoint>>& set_points);  // (6,8) each
  // (4,1): Stat, RF1 and RF2 of `len` channels from `first`, in one request.
  CallResult<std::vector<StatusEntry>> statuses(int first, int len);

  struct MacNetRequest {
    int fclass = 0;
    int fnum = 0;
    std::optional<int> chan;
    Json extra = Json::object();
  };
  std::vector<CallResult<Json>> macnet_many(const std::vector<MacNetRequest>& requests);
  // Any JSON-RPC requests, pipelined as above.
  std::vector<CallResult<Json>> exchange(const std::vector<std::pair<std::string, Json>>& requests);

  // Any MacNet function: params = FClass/FNum/Chan plus extra. Result != 0 is
  // reported as kRejected.
  CallResult<Json> macnet(int fclass, int fnum, std::optional<int> chan, const Json& extra = Json::object());
  // Any JSON-RPC method (simulator extensions). value = the "result" member.
  CallResult<Json> call(const std::string& method, const Json& params);

  const ClientCounters& counters() const { return counters_; }

 private:
  CallResult<Json> command(int fclass, int fnum, int chan, const Json& extra);
  // The echo of FClass, FNum and Chan, and Result != 0, on a MacNet reply.
  void check_macnet_reply(CallResult<Json>& r, int fclass, int fnum, std::optional<int> chan) const;
  CallResult<ChannelReadings> readings_from(const CallResult<Json>& r, int chan) const;
  CallResult<AuxReadings> aux_from(const CallResult<Json>& r, int chan) const;
  // exchange() in its parts: the link made ready (false: every request failed,
  // `out` says why), the requests written with fresh ids, and the replies the
  // framer holds matched to the requests still pending.
  bool open_for_exchange(std::vector<CallResult<Json>>& out);
  bool send_requests(const std::vector<std::pair<std::string, Json>>& requests, std::vector<std::int64_t>& ids,
                     std::vector<CallResult<Json>>& out);
  void take_replies(const std::vector<std::pair<std::string, Json>>& requests, const std::vector<std::int64_t>& ids,
                    std::vector<std::size_t>& pending, std::vector<CallResult<Json>>& out);
  std::int64_t idle_ms() const;  // since the last traffic

  std::unique_ptr<transport::ByteStream> stream_;
  NowFn now_;
  ClientOptions options_;
  ReplyFramer framer_;
  std::int64_t next_id_ = 1;
  // The ids of our latest requests, oldest first, so a late answer to one of
  // them is never taken for the current request's (bounded: kRecentIds).
  static constexpr std::size_t kRecentIds = 64;
  std::vector<std::int64_t> recent_ids_;
  // Integer ids the server answered with that were not ours (a server with a
  // fixed id, such as the manual's 1987): never given to a request of ours, so
  // the fixed id cannot come to look like an earlier request's (bounded).
  static constexpr std::size_t kServerIds = 8;
  std::vector<std::int64_t> server_ids_;
  std::int64_t take_id();
  // When the last request was written or reply read: how long the link had
  // been idle when the cycler closed it.
  std::chrono::steady_clock::time_point last_traffic_{};
  bool connected_once_ = false;
  std::vector<std::optional<TimePoint>> last_set_point_;  // per channel
  ClientCounters counters_;
};

}  // namespace hilstand::macnet
