#include "sim/rig_file.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "common/error.h"
#include "common/toml_reader.h"
#include "model/battery_file.h"

namespace hilstand::sim {
namespace {

constexpr std::string_view kFaultKinds =
    "\"drop\", \"stall\", \"delay\", \"garbage\", \"stick_relay\", \"ignore_setpoint\", \"throttle\", \"aux_voltage\", \"foreign_id\", \"ignore_end\" or \"ignore_eload\"";

std::chrono::duration<double> seconds(double s) { return std::chrono::duration<double>(s); }

void read_noise(TomlReader& r, const toml::table& t, NoiseConfig& n) {
  r.check_keys(t, {"current", "voltage", "aux_voltage", "aux_current"}, "[noise]");
  auto nonneg = [&](std::string_view key, Dimension d, double& out) {
    if (auto v = r.quantity(t, key, d, false)) {
      if (*v < 0) {
        r.error(r.node(t, key), fmt::format("noise '{}' is a standard deviation and cannot be negative", key));
      } else {
        out = *v;
      }
    }
  };
  nonneg("current", Dimension::kCurrent, n.current_a);
  nonneg("voltage", Dimension::kVoltage, n.voltage_v);
  nonneg("aux_voltage", Dimension::kVoltage, n.aux_voltage_v);
  nonneg("aux_current", Dimension::kCurrent, n.aux_current_a);
}

// A pack as written: the file's parameters and the deviations, kept so that a
// [[channel_group]] can add each channel's own spread to them.
struct PackSpec {
  BatteryParams file_params;
  double q_max_deviation = 0;
  double R_s_deviation = 0;
};

void read_pack(TomlReader& r, const toml::table& t, const std::filesystem::path& base, std::string_view section,
               PackConfig& pack, PackSpec& spec) {
  r.check_keys(t, {"battery", "q_max_deviation", "R_s_deviation", "min_voltage"}, fmt::format("[[{}.pack]]", section));
  const auto battery = r.string(t, "battery");
  const double dq = r.number(t, "q_max_deviation", false).value_or(0.0);
  const double dr = r.number(t, "R_s_deviation", false).value_or(0.0);
  if (dq <= -1.0) r.error(r.node(t, "q_max_deviation"), "q_max_deviation is relative (0.02 = +2 %) and must be > -1");
  if (dr <= -1.0) r.error(r.node(t, "R_s_deviation"), "R_s_deviation is relative (0.02 = +2 %) and must be > -1");
  if (auto v = r.quantity(t, "min_voltage", Dimension::kVoltage, false)) {
    if (*v < 0) r.error(r.node(t, "min_voltage"), "min_voltage cannot be negative (0 disables the limit)");
    pack.min_voltage_v = *v;
  }
  if (!battery) return;
  pack.battery_path = (base / *battery).lexically_normal().string();
  try {
    BatteryParams p = load_battery_file(pack.battery_path).params;
    spec = {p, dq, dr};
    p.q_max_c *= 1.0 + dq;
    p.R_s_ohm *= 1.0 + dr;
    // A negative q_max_deviation may take q_max below C_max: a weaker pack
    // than its file, which reaches its cut-off sooner (q_b would reach 0
    // before SOC 0, far below any cut-off). That is a pack a lab has, so it
    // is not an error; deviations > -1 keep q_max and R_s positive.
    pack.params = p;
  } catch (const InputError& e) {
    r.error(r.node(t, "battery"),
            fmt::format("battery file '{}' could not be loaded (the path is relative to the rig file):\n{}",
                        pack.battery_path, e.what()));
  }
}

// Reads a [[channel]] (section "channel") or a [[channel_group]]'s channel
// ("channel_group"). relays_seen is null for a group, which numbers and checks
// its relays per channel itself (relay_nodes says where each was written).
void read_channel(TomlReader& r, const toml::table& t, const std::filesystem::path& base, std::string_view section,
                  std::set<int>* relays_seen, ChannelConfig& ch, std::vector<PackSpec>& specs,
                  std::vector<const toml::node*>& relay_nodes) {
  if (section == "channel") r.check_keys(t, {"initial_soc", "pack", "relay", "eload"}, "[[channel]]");
  if (const auto* et = r.table(t, "eload", false)) {
    r.check_keys(*et, {"min_resistance", "max_resistance", "watchdog"}, fmt::format("[{}.eload]", section));
    EloadConfig e;
    const auto lo = r.quantity(*et, "min_resistance", Dimension::kResistance, true);
    const auto hi = r.quantity(*et, "max_resistance", Dimension::kResistance, true);
    if (lo && !(*lo > 0)) r.error(r.node(*et, "min_resistance"), "min_resistance must be positive");
    if (lo && hi && !(*hi >= *lo && std::isfinite(*hi))) {
      r.error(r.node(*et, "max_resistance"), "max_resistance must be finite and at least min_resistance");
    }
    if (auto wd = r.quantity(*et, "watchdog", Dimension::kTime, false)) {
      if (*wd < 0) r.error(r.node(*et, "watchdog"), "watchdog cannot be negative (0: the load has none)");
      e.watchdog = seconds(*wd);
    }
    e.min_resistance_ohm = lo.value_or(e.min_resistance_ohm);
    e.max_resistance_ohm = hi.value_or(e.max_resistance_ohm);
    ch.eload = e;
  }
  if (auto soc = r.number(t, "initial_soc", false)) {
    if (*soc < 0 || *soc > 1) r.error(r.node(t, "initial_soc"), "initial_soc must be within 0..1");
    ch.initial_soc = *soc;
  }
  const auto* packs = t.get_as<toml::array>("pack");
  if (!packs || packs->empty()) {
    r.error(t.source(), fmt::format("a channel needs at least one [[{}.pack]] (the paper's string has two)", section));
  } else {
    for (const auto& node : *packs) {
      if (!node.is_table()) {
        r.error(&node, fmt::format("each [[{}.pack]] must be a table", section));
        continue;
      }
      read_pack(r, *node.as_table(), base, section, ch.packs.emplace_back(), specs.emplace_back());
    }
  }
  if (const auto* relays = t.get_as<toml::array>("relay")) {
    for (const auto& node : *relays) {
      if (!node.is_table()) {
        r.error(&node, fmt::format("each [[{}.relay]] must be a table", section));
        continue;
      }
      const toml::table& rt = *node.as_table();
      r.check_keys(rt, {"relay", "resistance"}, fmt::format("[[{}.relay]]", section));
      RelayConfig rc;
      const auto number = r.integer(rt, "relay");
      const auto ohm = r.quantity(rt, "resistance", Dimension::kResistance);
      if (number && (*number < 1 || *number > kMaxRelay)) {
        r.error(r.node(rt, "relay"), fmt::format("relay must be a relay-board channel number, 1..{}", kMaxRelay));
      } else if (number && relays_seen && !relays_seen->insert(static_cast<int>(*number)).second) {
        r.error(r.node(rt, "relay"), fmt::format("relay {} is already used: one relay board serves the whole rig, "
                                                 "so relay numbers must be unique across channels",
                                                 *number));
      }
      if (ohm && !(*ohm > 0)) r.error(r.node(rt, "resistance"), "resistance must be positive");
      if (number && ohm) {
        rc.relay = static_cast<int>(*number);
        rc.resistance_ohm = *ohm;
        ch.relays.push_back(rc);
        relay_nodes.push_back(r.node(rt, "relay"));
      }
    }
  }
}

// SplitMix64 (Steele, Lea and Flood 2014): a fixed, portable mixing function,
// so a group's spread is the same on every platform and standard library
// (std::uniform_real_distribution is not specified bit for bit).
std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ULL;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ULL;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBULL;
  return x ^ (x >> 31);
}

}  // namespace

double channel_spread_unit(std::uint64_t seed, std::size_t channel, std::size_t pack, int which) {
  std::uint64_t h = splitmix64(seed);
  h = splitmix64(h ^ static_cast<std::uint64_t>(channel));
  h = splitmix64(h ^ static_cast<std::uint64_t>(pack));
  h = splitmix64(h ^ static_cast<std::uint64_t>(which));
  const double u01 = static_cast<double>(h >> 11) * 0x1.0p-53;  // [0, 1), 53 bits
  return 2.0 * u01 - 1.0;
}

namespace {

// A [[channel_group]]: `count` channels made from one description, appended
// after the channels so far. Each pack's q_max and R_s deviations get
// `spread * u` on top, u in [-1, 1) drawn from (seed, channel, pack), so the
// same seed gives the same packs. Channel k of the group has the bank's relays
// moved up by k * relay_stride.
void read_channel_group(TomlReader& r, const toml::table& t, const std::filesystem::path& base,
                        std::set<int>& relays_seen, RigConfig& rig) {
  r.check_keys(t,
               {"count", "initial_soc", "pack", "relay", "eload", "q_max_spread", "R_s_spread", "relay_stride"},
               "[[channel_group]]");
  const std::size_t errors_before = r.diagnostics().size();
  const auto count = r.integer(t, "count");
  if (count && (*count < 1 || *count > static_cast<std::int64_t>(kMaxChannels))) {
    r.error(r.node(t, "count"), fmt::format("count must be within 1..{} channels", kMaxChannels));
  } else if (count && rig.channels.size() + static_cast<std::size_t>(*count) > kMaxChannels) {
    r.error(r.node(t, "count"), fmt::format("this group takes the rig to {} channels; a rig has at most {}",
                                            rig.channels.size() + static_cast<std::size_t>(*count), kMaxChannels));
  }
  auto spread = [&](std::string_view key) {
    const double s = r.number(t, key, false).value_or(0.0);
    if (s < 0 || s >= 1) {
      r.error(r.node(t, key),
              fmt::format("{} is a relative half-width (0.01 = within +-1 %) and must be within [0, 1)", key));
      return 0.0;
    }
    return s;
  };
  const double q_spread = spread("q_max_spread");
  const double r_spread = spread("R_s_spread");
  ChannelConfig model;
  std::vector<PackSpec> specs;
  std::vector<const toml::node*> relay_nodes;
  read_channel(r, t, base, "channel_group", nullptr, model, specs, relay_nodes);
  for (std::size_t k = 0; k < specs.size(); ++k) {
    const auto* pack = t.get_as<toml::array>("pack")->get(k);
    const auto& sp = specs[k];
    if (sp.q_max_deviation - q_spread <= -1.0) {
      r.error(pack, "q_max_deviation - q_max_spread must be > -1 (q_max must stay positive)");
    }
    if (sp.R_s_deviation - r_spread <= -1.0) {
      r.error(pack, "R_s_deviation - R_s_spread must be > -1 (R_s must stay positive)");
    }
  }
  int lowest = kMaxRelay + 1, highest = 0;
  for (const auto& rc : model.relays) {
    lowest = std::min(lowest, rc.relay);
    highest = std::max(highest, rc.relay);
  }
  std::int64_t stride = model.relays.empty() ? 0 : highest - lowest + 1;
  if (auto s = r.integer(t, "relay_stride", false)) {
    if (*s < 1) r.error(r.node(t, "relay_stride"), "relay_stride must be at least 1");
    stride = *s;
  }
  if (!count || *count < 1 || r.diagnostics().size() != errors_before) return;  // each channel would repeat them
  const std::int64_t top = highest + (*count - 1) * stride;
  if (!model.relays.empty() && top > kMaxRelay) {
    r.error(r.node(t, "count"),
            fmt::format("{} channels with relay_stride {} need relays up to {}, but the one relay board has 1..{}: "
                        "give fewer channels a bank (a second [[channel_group]] without [[channel_group.relay]]) "
                        "or a smaller bank",
                        *count, stride, top, kMaxRelay));
    return;
  }
  for (std::int64_t i = 0; i < *count; ++i) {
    ChannelConfig ch = model;
    const std::size_t c = rig.channels.size();
    for (std::size_t k = 0; k < ch.packs.size(); ++k) {
      BatteryParams p = specs[k].file_params;
      p.q_max_c *= 1.0 + specs[k].q_max_deviation + q_spread * channel_spread_unit(rig.seed, c, k, 0);
      p.R_s_ohm *= 1.0 + specs[k].R_s_deviation + r_spread * channel_spread_unit(rig.seed, c, k, 1);
      ch.packs[k].params = p;
    }
    for (std::size_t j = 0; j < ch.relays.size(); ++j) {
      ch.relays[j].relay = model.relays[j].relay + static_cast<int>(i * stride);
      if (!relays_seen.insert(ch.relays[j].relay).second) {
        r.error(relay_nodes[j],
                fmt::format("relay {} (this group's channel {}, rig channel {}: relay + {} x relay_stride {}) is "
                            "already used: relay numbers must be unique on the one relay board; move the bank or "
                            "set relay_stride",
                            ch.relays[j].relay, i, c, i, stride));
        return;  // one collision says enough
      }
    }
    rig.channels.push_back(std::move(ch));
  }
}

void read_fault(TomlReader& r, const toml::table& t, const RigConfig& rig, FaultConfig& f) {
  r.check_keys(t, {"kind", "target", "at", "duration", "delay", "relay", "state", "pack", "voltage", "step", "entry"},
               "[[fault]]");
  if (auto kind = r.string(t, "kind")) {
    if (auto k = parse_fault_kind(*kind)) {
      f.kind = *k;
    } else {
      r.error(r.node(t, "kind"), fmt::format("unknown fault kind \"{}\" (expected {})", *kind, kFaultKinds));
    }
  }
  f.target = f.kind == FaultKind::kStickRelay    ? FaultTarget::kRelay
             : f.kind == FaultKind::kIgnoreEload ? FaultTarget::kEload
                                                 : FaultTarget::kCycler;
  if (auto target = r.string(t, "target", false)) {
    if (*target == "cycler") {
      f.target = FaultTarget::kCycler;
    } else if (*target == "relay") {
      f.target = FaultTarget::kRelay;
    } else if (*target == "eload") {
      f.target = FaultTarget::kEload;
    } else {
      r.error(r.node(t, "target"),
              fmt::format("target must be \"cycler\", \"relay\" or \"eload\", not \"{}\"", *target));
    }
  }
  if (f.kind == FaultKind::kIgnoreEload) {
    bool any = false;
    for (const auto& ch : rig.channels) any = any || ch.eload.has_value();
    if (!any) r.error(r.node(t, "kind"), "ignore_eload needs a channel with a [channel.eload]");
    if (f.target != FaultTarget::kEload) r.error(r.node(t, "target"), "ignore_eload acts on the electronic load: target must be \"eload\"");
  } else if (f.target == FaultTarget::kEload) {
    r.error(r.node(t, "target"), fmt::format("{} does not act on the electronic load; only ignore_eload does",
                                             fault_kind_name(f.kind)));
  }
  auto time = [&](std::string_view key, bool required) -> std::chrono::duration<double> {
    const auto v = r.quantity(t, key, Dimension::kTime, required);
    if (v && *v < 0) r.error(r.node(t, key), fmt::format("'{}' cannot be negative", key));
    return seconds(v.value_or(0.0));
  };
  f.at = time("at", true);
  f.duration = time("duration", false);
  f.delay = time("delay", f.kind == FaultKind::kDelay);
  if (f.kind == FaultKind::kStickRelay) {
    const auto relay = r.integer(t, "relay");
    const auto state = r.string(t, "state");
    if (relay) {
      bool known = false;
      for (const auto& ch : rig.channels) {
        for (const auto& rc : ch.relays) known = known || rc.relay == *relay;
      }
      if (!known) r.error(r.node(t, "relay"), fmt::format("relay {} is not in any [[channel.relay]]", *relay));
      f.relay = static_cast<int>(*relay);
    }
    if (state && *state != "closed" && *state != "open") {
      r.error(r.node(t, "state"), fmt::format("state must be \"closed\" or \"open\", not \"{}\"", *state));
    }
    f.stuck_closed = state && *state == "closed";
  }
  if (f.kind == FaultKind::kAuxVoltage) {
    const auto pack = r.integer(t, "pack");
    const std::size_t packs = rig.channels.empty() ? 0 : rig.channels.front().packs.size();
    if (pack && (*pack < 1 || static_cast<std::size_t>(*pack) > packs)) {
      r.error(r.node(t, "pack"), fmt::format("pack {} is not one of the string's packs 1..{}", *pack, packs));
    }
    f.pack = static_cast<int>(pack.value_or(0));
    f.voltage_v = r.quantity(t, "voltage", Dimension::kVoltage, true).value_or(0.0);
  }
  if (f.kind == FaultKind::kIgnoreEnd) {
    for (auto [key, out] : {std::pair{"step", &f.step}, std::pair{"entry", &f.entry}}) {
      const auto v = r.integer(t, key);
      if (v && *v < 1) r.error(r.node(t, key), fmt::format("'{}' is 1-based: 1 or more", key));
      *out = static_cast<int>(v.value_or(0));
    }
  }
  const bool on_cycler = f.kind == FaultKind::kIgnoreSetpoint || f.kind == FaultKind::kThrottle ||
                         f.kind == FaultKind::kAuxVoltage || f.kind == FaultKind::kForeignId ||
                         f.kind == FaultKind::kIgnoreEnd;
  if (on_cycler && f.target != FaultTarget::kCycler) {
    r.error(r.node(t, "target"), fmt::format("{} acts on the cycler: target must be \"cycler\"", fault_kind_name(f.kind)));
  }
  if (f.kind == FaultKind::kStickRelay && f.target != FaultTarget::kRelay) {
    r.error(r.node(t, "target"), "stick_relay acts on the relay bank: target must be \"relay\"");
  }
}

}  // namespace

std::string_view fault_kind_name(FaultKind k) {
  switch (k) {
    case FaultKind::kDrop: return "drop";
    case FaultKind::kStall: return "stall";
    case FaultKind::kDelay: return "delay";
    case FaultKind::kGarbage: return "garbage";
    case FaultKind::kStickRelay: return "stick_relay";
    case FaultKind::kIgnoreSetpoint: return "ignore_setpoint";
    case FaultKind::kThrottle: return "throttle";
    case FaultKind::kAuxVoltage: return "aux_voltage";
    case FaultKind::kForeignId: return "foreign_id";
    case FaultKind::kIgnoreEnd: return "ignore_end";
    case FaultKind::kIgnoreEload: return "ignore_eload";
  }
  return "?";
}

std::optional<FaultKind> parse_fault_kind(std::string_view name) {
  for (FaultKind k : {FaultKind::kDrop, FaultKind::kStall, FaultKind::kDelay, FaultKind::kGarbage,
                      FaultKind::kStickRelay, FaultKind::kIgnoreSetpoint, FaultKind::kThrottle,
                      FaultKind::kAuxVoltage, FaultKind::kForeignId, FaultKind::kIgnoreEnd, FaultKind::kIgnoreEload}) {
    if (fault_kind_name(k) == name) return k;
  }
  return std::nullopt;
}

RigConfig parse_rig_file(const std::string& path, std::string_view text) {
  TomlReader r(path, text);
  r.throw_if_errors();
  RigConfig rig;
  rig.path = path;
  const std::filesystem::path base = std::filesystem::path(path).parent_path();
  const toml::table& root = r.root();
  r.check_keys(root, {"rig", "noise", "channel", "channel_group", "fault"}, "the rig file");
  if (const auto* meta = r.table(root, "rig")) {
    r.check_keys(*meta, {"name", "seed", "system_id", "physics_step", "watchdog"}, "[rig]");
    rig.name = r.string(*meta, "name", false).value_or("");
    rig.system_id = r.string(*meta, "system_id", false).value_or(rig.system_id);
    if (auto seed = r.integer(*meta, "seed", false)) {
      if (*seed < 0) r.error(r.node(*meta, "seed"), "seed must be a non-negative integer");
      rig.seed = static_cast<std::uint64_t>(*seed);
    }
    if (auto step = r.quantity(*meta, "physics_step", Dimension::kTime, false)) {
      if (!(*step > 0) || *step > 1.0) r.error(r.node(*meta, "physics_step"), "physics_step must be within (0, 1] s");
      rig.physics_step = seconds(*step);
    }
    if (auto wd = r.quantity(*meta, "watchdog", Dimension::kTime, false)) {
      if (*wd < 0) r.error(r.node(*meta, "watchdog"), "watchdog cannot be negative (0 disables it)");
      rig.watchdog = seconds(*wd);
    }
  }
  if (const auto* noise = r.table(root, "noise", false)) read_noise(r, *noise, rig.noise);
  std::set<int> relays_seen;
  const auto* channels = root.get_as<toml::array>("channel");
  const auto* groups = root.get_as<toml::array>("channel_group");
  if ((!channels || channels->empty()) && (!groups || groups->empty())) {
    r.error_at_file(
        "missing [[channel]]: a rig needs at least one cycler channel (a [[channel]] or a [[channel_group]])");
  }
  // Channels are numbered in file order by kind: the [[channel]]s first, then each group's.
  if (channels) {
    for (const auto& node : *channels) {
      if (!node.is_table()) {
        r.error(&node, "each [[channel]] must be a table");
        continue;
      }
      std::vector<PackSpec> specs;
      std::vector<const toml::node*> relay_nodes;
      read_channel(r, *node.as_table(), base, "channel", &relays_seen, rig.channels.emplace_back(), specs, relay_nodes);
    }
  }
  if (groups) {
    for (const auto& node : *groups) {
      if (!node.is_table()) {
        r.error(&node, "each [[channel_group]] must be a table");
        continue;
      }
      read_channel_group(r, *node.as_table(), base, relays_seen, rig);
    }
  }
  if (const auto* faults = root.get_as<toml::array>("fault")) {
    for (const auto& node : *faults) {
      if (!node.is_table()) {
        r.error(&node, "each [[fault]] must be a table");
        continue;
      }
      read_fault(r, *node.as_table(), rig, rig.faults.emplace_back());
    }
  }
  r.throw_if_errors();
  return rig;
}

RigConfig load_rig_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, 0, "cannot open rig file for reading");
  std::ostringstream buffer;
  buffer << in.rdbuf();
  return parse_rig_file(path, buffer.str());
}

}  // namespace hilstand::sim
