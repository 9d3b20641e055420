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
  std::map<std::string, std::variant<sim::RigConfig, std::string>> rigs;  // the rig, or why it did not load
};

std::vector<Diagnostic> check_stand(const experiments::Experiment& e, const std::string& file, RigFileCache* rigs) {
  using experiments::StandSpec;
  std::vector<Diagnostic> out;
  const std::string run = e.variation.empty() ? fmt::format("run '{}'", e.name)
                                              : fmt::format("run '{}' ({})", e.name, e.variation);
  auto problem = [&](std::string message) { out.push_back({file, 0, 0, fmt::format("{}: {}", run, message)}); };

  if (e.replay_mode == experiments::ReplayMode::kWaveform && !e.procedure && !e.profile.time_s.empty()) {
    // The waveform the run will write, checked as the cycler would check it.
    macnet::WaveformLimits limits;
    limits.max_rows = e.stand.waveform_max_rows;
    const WaveformFiles files = waveform_files(waveform_play(make_run_plan(e, 0)), limits);
    for (const auto& p : files.problems) {
      problem(fmt::format("[profile] mode = \"waveform\": {} (waveform {}, {} rows from '{}')", p, files.name,
                          files.rows, e.profile_path));
    }
  }

  relay::RelayBankConfig bank;  // the tolerance the run's RelayBank uses
  std::string bank_where;
  const bool use_eload = e.stand.load == StandSpec::Load::kElectronicLoad;
  eload::ElectronicLoadConfig load;
  std::string load_where;
  if (e.stand.kind == StandSpec::Kind::kSimulatedRig) {
    RigFileCache own;
    RigFileCache& cache = rigs ? *rigs : own;
    auto [it, fresh] = cache.rigs.try_emplace(e.stand.rig_path);
    if (fresh) {
      try {
        it->second = sim::load_rig_file(e.stand.rig_path);
      } catch (const InputError& err) {
        it->second = std::string(err.what());
      }
    }
    if (const auto* error = std::get_if<std::string>(&it->second)) {
      problem(fmt::format("rig file '{}' could not be loaded:\n{}", e.stand.rig_path, indent(*error)));
      return out;
    }
    const sim::RigConfig& rig = std::get<sim::RigConfig>(it->second);
    const auto channel = static_cast<std::size_t>(e.stand.channel - 1);
    if (channel >= rig.channels.size()) {
      problem(fmt::format("[stand] channel {}: the rig '{}' has {} channel(s)", e.stand.channel, e.stand.rig_path,
                          rig.channels.size()));
      return out;
    }
    for (const auto& r : rig.channels[channel].relays) bank.channels.push_back({r.relay, r.resistance_ohm});
    bank_where = fmt::format("channel {} of rig '{}'", e.stand.channel, e.stand.rig_path);
    if (use_eload) {
      const auto& el = rig.channels[channel].eload;
      if (!el) {
        problem(fmt::format("[stand] load = \"eload\", but channel {} of rig '{}' has no electronic load; add a "
                            "[channel.eload] to the rig file or use the relay bank",
                            e.stand.channel, e.stand.rig_path));
        return out;
      }
      load.min_resistance_ohm = el->min_resistance_ohm;
      load.max_resistance_ohm = el->max_resistance_ohm;
      load.watchdog_s = el->watchdog.count();
      load_where = fmt::format("the electronic load of channel {} of rig '{}'", e.stand.channel, e.stand.rig_path);
    }
  } else if (use_eload) {
    for (auto [key, uri] : {std::pair{"cycler", &e.stand.cycler_uri}, std::pair{"eload_uri", &e.stand.eload_uri}}) {
      try {
        (void)transport::parse_link_uri(*uri);
      } catch (const InputError& err) {
        problem(fmt::format("[stand] {}: {}", key, err.what()));
      }
    }
    load.min_resistance_ohm = e.stand.eload_min_resistance_ohm;
    load.max_resistance_ohm = e.stand.eload_max_resistance_ohm;
    load.watchdog_s = e.stand.eload_watchdog_s;
    load_where = fmt::format("the electronic load {}", e.stand.eload_uri);
  } else {
    // Parsed as the run's make_stream parses them (default serial settings).
    for (auto [key, uri] : {std::pair{"cycler", &e.stand.cycler_uri}, std::pair{"relays", &e.stand.relay_uri}}) {
      try {
        (void)transport::parse_link_uri(*uri);
      } catch (const InputError& err) {
        problem(fmt::format("[stand] {}: {}", key, err.what()));
      }
    }
    for (const auto& r : e.stand.relay_bank) bank.channels.push_back({r.relay, r.resistance_ohm});
    bank_where = "the stand's relay bank ([[stand.relay]])";
  }
  if (use_eload) {
    try {
      eload::validate(load, load_where);
    } catch (const InputError& err) {
      problem(err.what());
      return out;
    }
    for (const auto& p : e.parasitic) {
      if (p.resistance_ohm >= load.min_resistance_ohm && p.resistance_ohm <= load.max_resistance_ohm) continue;
      problem(fmt::format("the parasitic load of {} ohm at {} s is outside the range of {} ({}..{} ohm); schedule a "
                          "resistance within it",
                          p.resistance_ohm, p.at_s, load_where, load.min_resistance_ohm, load.max_resistance_ohm));
    }
    return out;
  }
  try {
    relay::validate(bank, bank_where);
  } catch (const InputError& err) {
    problem(err.what());
    return out;
  }
  for (const auto& p : e.parasitic) {
    if (relay::choose_channels(bank, p.resistance_ohm)) continue;
    relay::RelayBankConfig any = bank;
    any.tolerance_fraction = std::numeric_limits<double>::infinity();
    const auto closest = relay::choose_channels(any, p.resistance_ohm);
    problem(fmt::format("the parasitic load of {} ohm at {} s cannot be made by {} within {} % ({}){}; schedule a "
                        "resistance the bank can make, or add the resistor to it",
                        p.resistance_ohm, p.at_s, bank_where, bank.tolerance_fraction * 100, bank_text(bank),
                        closest ? fmt::format("; the closest it makes is {:.4g} ohm", closest->resistance_ohm) : ""));
  }
  return out;
}

experiments::Loaded<experiments::Campaign> read_checked_plan(const std::string& path, const std::vector<int>& channels) {
  auto loaded = experiments::read_plan(path);
  if (!loaded.ok()) return loaded;
  if (!channels.empty()) {
    try {
      experiments::schedule_on_channels(*loaded.value, channels);
    } catch (const InputError& e) {
      loaded.diagnostics.push_back({path, 0, 0, e.what()});
      loaded.value.reset();
      return loaded;
    }
  }
  const experiments::Campaign& c = *loaded.value;
  RigFileCache rigs;
  for (const auto& e : c.experiments) {
    const std::string file = e.variation.empty() || !c.channels.empty() ? e.path : path;
    // Each experiment on each channel it may be given.
    std::vector<int> on = c.channels.empty() || !c.parallel ? std::vector<int>{e.stand.channel} : c.channels;
    for (int ch : on) {
      experiments::Experiment at = e;
      at.stand.channel = ch;
      const auto ds = check_stand(at, file, &rigs);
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
