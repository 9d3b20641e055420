#include "relay/relay_bank.h"

#include <algorithm>
#include <cmath>
#include <set>

#include <fmt/format.h>

#include "common/error.h"

namespace hilstand::relay {

void validate(const RelayBankConfig& config, const std::string& source) {
  if (config.channels.size() > 16) {
    throw InputError(source, 0,
                     fmt::format("relay bank has {} channels; at most 16 are supported", config.channels.size()));
  }
  if (!(config.tolerance_fraction >= 0)) {
    throw InputError(source, 0, fmt::format("relay bank tolerance {} must be >= 0", config.tolerance_fraction));
  }
  std::set<int> seen;
  for (const auto& c : config.channels) {
    if (c.channel < 1 || c.channel > kMaxChannel) {
      throw InputError(source, 0, fmt::format("relay channel {} is outside 1..{}", c.channel, kMaxChannel));
    }
    if (!seen.insert(c.channel).second) {
      throw InputError(source, 0, fmt::format("relay channel {} appears twice", c.channel));
    }
    if (!(c.resistance_ohm > 0) || !std::isfinite(c.resistance_ohm)) {
      throw InputError(source, 0,
                       fmt::format("relay channel {} resistance {} ohm must be positive", c.channel, c.resistance_ohm));
    }
  }
}

std::optional<ChannelChoice> choose_channels(const RelayBankConfig& config, double resistance_ohm) {
  if (std::isinf(resistance_ohm) && resistance_ohm > 0) return ChannelChoice{};
  if (!(resistance_ohm > 0)) return std::nullopt;
  const std::size_t n = config.channels.size();
  std::optional<ChannelChoice> best;
  double best_error = 0;
  std::size_t best_count = 0;
  for (std::uint32_t mask = 1; mask < (1u << n); ++mask) {
    double conductance_s = 0;  // parallel resistors: conductances add
    std::size_t count = 0;
    for (std::size_t i = 0; i < n; ++i) {
      if (mask & (1u << i)) {
        conductance_s += 1.0 / config.channels[i].resistance_ohm;
        ++count;
      }
    }
    const double r = 1.0 / conductance_s;
    const double error = std::abs(r - resistance_ohm);
    if (error > config.tolerance_fraction * resistance_ohm) continue;
    if (!best || error < best_error - 1e-12 || (std::abs(error - best_error) <= 1e-12 && count < best_count)) {
      ChannelChoice c;
      for (std::size_t i = 0; i < n; ++i) {
        if (mask & (1u << i)) c.channels.push_back(config.channels[i].channel);
      }
      std::sort(c.channels.begin(), c.channels.end());
      c.resistance_ohm = r;
      best = std::move(c);
      best_error = error;
      best_count = count;
    }
  }
  return best;
}

RelayBank::RelayBank(std::unique_ptr<transport::ByteStream> stream, RelayBankConfig config, RelayBankOptions options)
    : stream_(std::move(stream)), config_(std::move(config)), options_(std::move(options)) {
  validate(config_, stream_->uri());
}

RelayBank::~RelayBank() { close(); }

bool RelayBank::send(int channel, bool closed, std::string& error) {
  const transport::IoResult r = stream_->write(encode_relay_command({channel, closed}), options_.write_timeout);
  if (!r.ok()) {
    error = r.message;
    return false;
  }
  ++counters_.commands_sent;
  return true;
}

bool RelayBank::open_every_channel(std::string& error) {
  bool all = true;
  for (const auto& c : config_.channels) {
    if (!stream_->is_open()) return false;
    if (!send(c.channel, false, error)) all = false;
  }
  if (all) commanded_ = ChannelChoice{};
  return all;
}

LoadResult RelayBank::connect() {
  if (stream_->is_open()) return {LoadStatus::kOk, commanded_.resistance_ohm, {}};
  const transport::IoResult r = transport::connect_with_backoff(*stream_, options_.reconnect, options_.sleep);
  if (!r.ok()) return {LoadStatus::kLinkDown, kOpenCircuitOhm, r.message};
  if (connected_once_) ++counters_.reconnects;
  connected_once_ = true;
  std::string error;
  // Whatever the board held before (another program, a crash), start open.
  if (!open_every_channel(error)) {
    return {LoadStatus::kLinkDown, kOpenCircuitOhm, fmt::format("{}: opening all relays failed: {}", stream_->uri(), error)};
  }
  return {};
}

void RelayBank::close() {
  if (stream_->is_open()) {
    std::string ignored;
    open_every_channel(ignored);
  }
  stream_->close();
  commanded_ = ChannelChoice{};
}

LoadResult RelayBank::lost_link(const std::string& error) {
  ++counters_.link_losses;
  stream_->close();
  commanded_ = ChannelChoice{};
  // Try to reach the board again at once, only to open everything.
  LoadResult again = connect();
  const std::string reopened = again.ok() ? "relays reopened after reconnect" : "relays NOT confirmed open";
  return {LoadStatus::kLinkDown, kOpenCircuitOhm, fmt::format("{}: {}; {}", stream_->uri(), error, reopened)};
}

LoadResult RelayBank::open_all() {
  if (!stream_->is_open()) {
    LoadResult c = connect();  // connect() opens every relay
    return c;
  }
  std::string error;
  if (!open_every_channel(error)) return lost_link(error);
  return {};
}

LoadResult RelayBank::set_relay(int channel, bool closed) {
  const auto in_bank = std::find_if(config_.channels.begin(), config_.channels.end(),
                                    [&](const RelayChannelConfig& c) { return c.channel == channel; });
  if (in_bank == config_.channels.end()) {
    return {LoadStatus::kNoCombination, commanded_.resistance_ohm,
            fmt::format("{}: relay {} is not in the bank", stream_->uri(), channel)};
  }
  if (!stream_->is_open()) {
    if (LoadResult c = connect(); !c.ok()) return c;
  }
  std::string error;
  if (!send(channel, closed, error)) return lost_link(error);
  auto& now = commanded_.channels;
  now.erase(std::remove(now.begin(), now.end(), channel), now.end());
  if (closed) now.insert(std::upper_bound(now.begin(), now.end(), channel), channel);
  double conductance = 0;
  for (const auto& c : config_.channels) {
    if (std::binary_search(now.begin(), now.end(), c.channel)) conductance += 1.0 / c.resistance_ohm;
  }
  commanded_.resistance_ohm = conductance > 0 ? 1.0 / conductance : kOpenCircuitOhm;
  return {LoadStatus::kOk, commanded_.resistance_ohm, {}};
}

LoadResult RelayBank::set_resistance(double resistance_ohm) {
  const auto choice = choose_channels(config_, resistance_ohm);
  if (!choice) {
    std::string available;
    for (const auto& c : config_.channels) available += fmt::format(" ch{}={}ohm", c.channel, c.resistance_ohm);
    return {LoadStatus::kNoCombination, commanded_.resistance_ohm,
            fmt::format("{}: no combination of relay channels gives {} ohm within {} % (channels:{})", stream_->uri(),
                        resistance_ohm, config_.tolerance_fraction * 100, available)};
  }
  if (!stream_->is_open()) {
    if (LoadResult c = connect(); !c.ok()) return c;
  }
  std::string error;
  const auto& old = commanded_.channels;
  for (int ch : old) {  // break before make
    if (!std::binary_search(choice->channels.begin(), choice->channels.end(), ch) && !send(ch, false, error)) {
      return lost_link(error);
    }
  }
  for (int ch : choice->channels) {
    if (!std::binary_search(old.begin(), old.end(), ch) && !send(ch, true, error)) return lost_link(error);
  }
  commanded_ = *choice;
  return {LoadStatus::kOk, commanded_.resistance_ohm, {}};
}

}  // namespace hilstand::relay
