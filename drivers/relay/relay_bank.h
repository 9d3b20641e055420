#pragma once
// The relay bank: N relays, each switching a fixed resistor across the
// battery string (paper Section 7: resistors switched across the packs to
// emulate a parasitic drain). It is a device driver; the role the runner
// sees is hilstand::ParasiticLoad (src/runner/stand.h), which
// drivers/stand/RelayParasiticLoad implements over this class. Another device
// (an SCPI electronic load in constant-resistance mode) would get its own
// driver and its own adapter to that role.

#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "common/open_circuit.h"
#include "relay/relay_codec.h"
#include "transport/byte_stream.h"

namespace hilstand::relay {

enum class LoadStatus {
  kOk,
  kNoCombination,  // no set of channels gives the resistance within tolerance; nothing changed
  kLinkDown,       // the device could not be reached; relays commanded open on reconnect
};

struct LoadResult {
  LoadStatus status = LoadStatus::kOk;
  double resistance_ohm = kOpenCircuitOhm;  // what is across the string now (as commanded)
  std::string message;
  bool ok() const { return status == LoadStatus::kOk; }
};

struct RelayChannelConfig {
  int channel = 1;  // 1-based board channel
  double resistance_ohm = 0;
};

struct RelayBankConfig {
  std::vector<RelayChannelConfig> channels;
  double tolerance_fraction = 0.02;  // |R_chosen - R_asked| <= tolerance * R_asked
};

// Throws InputError (naming `source`, e.g. the rig file) for channels outside
// 1..255, duplicate channels, non-positive resistances, more than 16 channels
// (the subset search is exhaustive) or a negative tolerance.
void validate(const RelayBankConfig& config, const std::string& source);

struct ChannelChoice {
  std::vector<int> channels;  // ascending; empty = all open
  double resistance_ohm = kOpenCircuitOhm;  // parallel combination: 1/R = sum 1/R_i
};

// The subset of channels whose parallel resistance is closest to the request,
// fewest channels among equals; nullopt when none is within tolerance.
std::optional<ChannelChoice> choose_channels(const RelayBankConfig& config, double resistance_ohm);

struct RelayBankOptions {
  transport::Timeout write_timeout{500};
  transport::BackoffPolicy reconnect;
  transport::Sleeper sleep = transport::real_sleeper();
};

// A relay board speaking the A0-framing over a ByteStream. Break before make:
// relays to open are opened before new ones close, so the string never sees
// less resistance than either the old or the new setting.
class RelayBank final {
 public:
  RelayBank(std::unique_ptr<transport::ByteStream> stream, RelayBankConfig config, RelayBankOptions options = {});
  ~RelayBank();  // opens every relay (best effort) and closes the link
  RelayBank(const RelayBank&) = delete;
  RelayBank& operator=(const RelayBank&) = delete;

  // Connects and opens every configured relay before anything else.
  LoadResult connect();
  // Opens every relay, then closes the link.
  void close();
  bool is_open() const { return stream_->is_open(); }

  // Puts resistance_ohm across the string (kOpenCircuitOhm: nothing).
  LoadResult set_resistance(double resistance_ohm);
  // Disconnects every resistor. Safe to call at any time, also after a failure.
  LoadResult open_all();
  // One relay of the bank, closed or opened, as a proxy passes on its client's
  // command (drivers/guard); kNoCombination for a relay not in the bank.
  LoadResult set_relay(int channel, bool closed);
  // The resistance as last commanded successfully (kOpenCircuitOhm when open
  // or unknown-and-reopened).
  double resistance_ohm() const { return commanded_.resistance_ohm; }
  const std::vector<int>& closed_channels() const { return commanded_.channels; }

  struct Counters {
    std::uint64_t commands_sent = 0;
    std::uint64_t link_losses = 0;
    std::uint64_t reconnects = 0;
  };
  const Counters& counters() const { return counters_; }

 private:
  bool send(int channel, bool closed, std::string& error);
  // After a failed write: the board's state is unknown. Reconnect and open all.
  LoadResult lost_link(const std::string& error);
  bool open_every_channel(std::string& error);

  std::unique_ptr<transport::ByteStream> stream_;
  RelayBankConfig config_;
  RelayBankOptions options_;
  ChannelChoice commanded_;
  bool connected_once_ = false;
  Counters counters_;
};

}  // namespace hilstand::relay
