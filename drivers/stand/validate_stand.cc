#include "stand/validate_stand.h"

#include <fmt/format.h>

#include <algorithm>

#include <limits>
#include <map>
#include <string>
#include <variant>
#include <utility>

#include "common/error.h"
#include "campaign/campaign.h"
#include "eload/electronic_load.h"
#include "relay/relay_bank.h"
#include "runner/runner.h"
#include "stand/macnet_stand.h"
#include "stand/stand_sources.h"
#include "sim/sim_channel.h"
#include "common/table.h"
#include "sim/rig_file.h"
#include "transport/byte_stream.h"

namespace hilstand {
namespace {

std::string indent(const std::string& text) {
  std::string out = "  ";
  for (char c : text) {
    out += c;
    if (c == '\n') out += "  ";
  }
  return out;
}

std::string bank_text(const relay::RelayBankConfig& bank) {
  std::string s;
  for (const auto& c : bank.channels) {
    s += fmt::format("{}relay {}: {} ohm", s.empty() ? "" : ", ", c.channel, c.resistance_ohm);
  }
  return s.empty() ? "no relays" : s;
}

}  // namespace

struct RigFileCache {
  // The rig, or why it did not load.
  std::map<std::string, std::variant<sim::RigConfig, std::string>> rigs;
};

namespace {

// The stand one run drives, as far as the experiment names it.
struct StandUnderTest {
  relay::RelayBankConfig bank;  // the tolerance the run's RelayBank uses
  std::string bank_where;
  eload::ElectronicLoadConfig load;
  std::string load_where;
  const sim::RigConfig* rig = nullptr;  // a simulated rig
  bool known = false;                   // the stand was read: check its load
};

// The simulated rig's channel: its bank or its electronic load.
void rig_stand(const experiments::Experiment& e, RigFileCache& cache, StandSources& at, const std::string& run,
               std::vector<Diagnostic>& out, StandUnderTest& s) {
  using experiments::StandSpec;
  auto [it, fresh] = cache.rigs.try_emplace(e.stand.rig_path);
  if (fresh) {
    try {
      it->second = sim::load_rig_file(e.stand.rig_path);
    } catch (const InputError& err) {
      it->second = std::string(err.what());
    }
  }
  if (const auto* error = std::get_if<std::string>(&it->second)) {
    out.push_back(at.at("stand", "rig", fmt::format("{}: rig file '{}' could not be loaded:\n{}", run,
                                                    e.stand.rig_path, indent(*error))));
    return;
  }
  const sim::RigConfig& rig = std::get<sim::RigConfig>(it->second);
  const auto channel = static_cast<std::size_t>(e.stand.channel - 1);
  if (channel >= rig.channels.size()) {
    out.push_back(at.at("stand", "channel", fmt::format("{}: [stand] channel {}: the rig '{}' has {} channel(s)", run,
                                                        e.stand.channel, e.stand.rig_path, rig.channels.size())));
    return;
  }
  const std::size_t rig_packs = rig.channels[channel].packs.size();
  if (!e.battery.packs.empty() && rig_packs != e.battery.packs.size()) {
    out.push_back(at.at("battery", "", fmt::format("{}: the experiment models {} pack(s), but channel {} of rig '{}' "
                                                   "has {}; model each pack of the channel's string",
                                                   run, e.battery.packs.size(), e.stand.channel, e.stand.rig_path,
                                                   rig_packs)));
  }
  s.rig = &rig;
  for (const auto& r : rig.channels[channel].relays) s.bank.channels.push_back({r.relay, r.resistance_ohm});
  s.bank_where = fmt::format("channel {} of rig '{}'", e.stand.channel, e.stand.rig_path);
  if (e.stand.load == StandSpec::Load::kElectronicLoad) {
    const auto& el = rig.channels[channel].eload;
    if (!el) {
      out.push_back(at.at("stand", "load",
                          fmt::format("{}: [stand] load = \"eload\", but channel {} of rig '{}' has no electronic "
                                      "load; add a [channel.eload] to the rig file or use the relay bank",
                                      run, e.stand.channel, e.stand.rig_path)));
      return;
    }
    s.load.min_resistance_ohm = el->min_resistance_ohm;
    s.load.max_resistance_ohm = el->max_resistance_ohm;
    s.load.watchdog_s = el->watchdog.count();
    s.load_where = fmt::format("the electronic load of channel {} of rig '{}'", e.stand.channel, e.stand.rig_path);
  }
  s.known = true;
}

// Hardware: the URIs as the run's make_stream parses them (default serial
// settings), and the bank or the load as written.
void hardware_stand(const experiments::Experiment& e, StandSources& at, const std::string& run,
                    std::vector<Diagnostic>& out, StandUnderTest& s) {
  using experiments::StandSpec;
  const bool use_eload = e.stand.load == StandSpec::Load::kElectronicLoad;
  for (auto [key, uri] : {std::pair{"cycler", &e.stand.cycler_uri},
                          use_eload ? std::pair{"eload_uri", &e.stand.eload_uri} : std::pair{"relays", &e.stand.relay_uri}}) {
    if (uri->empty()) continue;  // not read: reported where it was
    try {
      (void)transport::parse_link_uri(*uri);
    } catch (const InputError& err) {
      out.push_back(at.at("stand", key, fmt::format("{}: [stand] {}: {}", run, key, err.what())));
    }
  }
  if (use_eload) {
    s.load.min_resistance_ohm = e.stand.eload_min_resistance_ohm;
    s.load.max_resistance_ohm = e.stand.eload_max_resistance_ohm;
    s.load.watchdog_s = e.stand.eload_watchdog_s;
    s.load_where = fmt::format("the electronic load {}", e.stand.eload_uri);
    s.known = s.load.max_resistance_ohm > 0;  // 0: not read, reported where it was
    return;
  }
  for (const auto& r : e.stand.relay_bank) s.bank.channels.push_back({r.relay, r.resistance_ohm});
  s.bank_where = "the stand's relay bank ([[stand.relay]])";
  s.known = !s.bank.channels.empty();  // none: reported where [[stand.relay]] was read
}

// Each scheduled resistance against the load that makes it.
void check_load(const experiments::Experiment& e, StandSources& at, const std::string& run,
                std::vector<Diagnostic>& out, const StandUnderTest& s) {
  if (e.stand.load == experiments::StandSpec::Load::kElectronicLoad) {
    try {
      eload::validate(s.load, s.load_where);
    } catch (const InputError& err) {
      out.push_back(at.at("stand", "load", fmt::format("{}: {}", run, err.what())));
      return;
    }
    for (const auto& p : e.parasitic) {
      if (p.resistance_ohm >= s.load.min_resistance_ohm && p.resistance_ohm <= s.load.max_resistance_ohm) continue;
      out.push_back(at.at_parasitic(
          p, fmt::format("{}: the parasitic load of {} ohm at {} s is outside the range of {} ({}..{} ohm); schedule "
                         "a resistance within it",
                         run, p.resistance_ohm, p.at_s, s.load_where, s.load.min_resistance_ohm,
                         s.load.max_resistance_ohm)));
    }
    return;
  }
  try {
    relay::validate(s.bank, s.bank_where);
  } catch (const InputError& err) {
    out.push_back(at.at("stand", s.rig ? "rig" : "relay", fmt::format("{}: {}", run, err.what())));
    return;
  }
  for (const auto& p : e.parasitic) {
    if (relay::choose_channels(s.bank, p.resistance_ohm)) continue;
    relay::RelayBankConfig any = s.bank;
    any.tolerance_fraction = std::numeric_limits<double>::infinity();
    const auto closest = relay::choose_channels(any, p.resistance_ohm);
    out.push_back(at.at_parasitic(
        p, fmt::format("{}: the parasitic load of {} ohm at {} s cannot be made by {} within {} % ({}){}; schedule a "
                       "resistance the bank can make, or add the resistor to it",
                       run, p.resistance_ohm, p.at_s, s.bank_where, s.bank.tolerance_fraction * 100,
                       bank_text(s.bank),
                       closest ? fmt::format("; the closest it makes is {:.4g} ohm", closest->resistance_ohm) : "")));
  }
}

}  // namespace

std::vector<Diagnostic> check_stand(const experiments::Experiment& e, const std::string& file, RigFileCache* rigs,
                                    const experiments::Campaign* campaign) {
  using experiments::StandSpec;
  std::vector<Diagnostic> out;
  const std::string run = e.variation.empty() ? fmt::format("run '{}'", e.name)
                                              : fmt::format("run '{}' ({})", e.name, e.variation);
  StandSources at(e, campaign, file);

  const bool replayable = !e.procedure && !e.profile.time_s.empty() && e.profile.kind == LoadProfile::Kind::kCurrent &&
                          !e.battery.packs.empty() && e.safety.pack_min_voltage_v > 0;
  if (e.replay_mode == experiments::ReplayMode::kWaveform && replayable) {
    // The waveform the run will write, checked as the cycler would check it.
    macnet::WaveformLimits limits;
    limits.max_rows = e.stand.waveform_max_rows;
    const WaveformFiles files = waveform_files(waveform_play(make_run_plan(e, 0)), limits);
    for (const auto& p : files.problems) {
      out.push_back(at.at("profile", "mode",
                          fmt::format("{}: [profile] mode = \"waveform\": {} (waveform {}, {} rows from '{}')", run, p,
                                      files.name, files.rows, e.profile_path)));
    }
  }

  StandUnderTest stand;
  if (e.stand.kind == StandSpec::Kind::kSimulatedRig) {
    if (e.stand.rig_path.empty()) return out;  // not read: reported where it was
    RigFileCache own;
    rig_stand(e, rigs ? *rigs : own, at, run, out, stand);
    if (stand.rig) check_channel_range(e, sim::SimChannel::kMaxCurrentA, stand.bank_where, at, run, out);
  } else {
    hardware_stand(e, at, run, out, stand);
  }
  if (stand.known) check_load(e, at, run, out, stand);
  return out;
}

experiments::Loaded<experiments::Campaign> read_checked_plan(const std::string& path, const std::vector<int>& channels) {
  auto loaded = experiments::read_plan(path);
  // The stand as far as the files name it, in the same pass as the files' own
  // problems: a user fixes everything at once.
  if (!loaded.partial) return loaded;
  experiments::Campaign& c = *loaded.partial;
  if (!channels.empty()) {
    try {
      experiments::schedule_on_channels(c, channels);
      if (loaded.value) experiments::schedule_on_channels(*loaded.value, channels);
    } catch (const InputError& e) {
      loaded.diagnostics.push_back({path, 0, 0, fmt::format("--channels: {}", e.what())});  // the command line: no file line
      loaded.value.reset();
      return loaded;
    }
  }
  RigFileCache rigs;
  for (const auto& e : c.experiments) {
    const std::string file = e.variation.empty() || !c.channels.empty() ? e.path : path;
    // Each experiment on each channel it may be given.
    std::vector<int> on = c.channels.empty() || !c.parallel ? std::vector<int>{e.stand.channel} : c.channels;
    for (int ch : on) {
      experiments::Experiment at = e;
      at.stand.channel = ch;
      const auto ds = check_stand(at, file, &rigs, &c);
      for (const auto& d : ds) {
        const bool seen = std::any_of(loaded.diagnostics.begin(), loaded.diagnostics.end(),
                                      [&](const Diagnostic& x) { return x.format() == d.format(); });
        if (!seen) loaded.diagnostics.push_back(d);
      }
    }
  }
  if (!loaded.ok()) loaded.value.reset();
  return loaded;
}

experiments::Campaign load_checked_plan(const std::string& path, const std::vector<int>& channels) {
  auto loaded = read_checked_plan(path, channels);
  if (!loaded.ok()) {
    std::string message;
    for (const auto& d : loaded.diagnostics) {
      if (!message.empty()) message += '\n';  // not "" + string&&: GCC 12's -Wrestrict false positive at -O3
      message += d.format();
    }
    throw InputError(message);
  }
  return std::move(*loaded.value);
}

}  // namespace hilstand
