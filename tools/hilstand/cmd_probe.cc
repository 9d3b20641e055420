// hilstand probe URI: is a cycler there, and what does it say? Prints the
// system information, then each channel's status, readings and aux inputs.
// Exits 1 with a message naming the URI when nothing answers within the timeout.
//
// hilstand probe FILE.toml: the stand of an experiment (or of each distinct
// stand of a campaign), checked for that experiment (drivers/stand/probe.h):
// one line per check, OK / WARN / FAIL, with what to change for each problem.
// Exits 0 when nothing failed, 1 otherwise, 2 for a file that does not validate.

#include <fmt/format.h>

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <memory>
#include <set>

#include "commands.h"
#include "macnet/client.h"
#include "stand/probe.h"
#include "stand/validate_stand.h"
#include "transport/byte_stream.h"

namespace hilstand::cli {
namespace {

struct ProbeArgs {
  std::string uri;  // or an experiment / campaign file
  int timeout_ms = 1000;
  int attempts = 2;
  bool click_relays = false;
  bool json = false;
  std::string sim;
};

std::string link_counters(const macnet::ClientCounters& c) {
  return fmt::format("cycler link: {} request(s), {} repl(ies) matched, {} with a foreign id accepted, {} stale "
                     "dropped, {} bad frame(s), {} timeout(s), {} reconnect(s) ({} after the cycler closed the link)",
                     c.requests_sent, c.replies_matched, c.foreign_id_replies_accepted, c.stale_replies_dropped,
                     c.bad_frames_dropped, c.timeouts, c.reconnects, c.closed_by_peer);
}

bool is_plan_file(const std::string& arg) {
  std::error_code ec;
  return arg.ends_with(".toml") || std::filesystem::is_regular_file(arg, ec);
}

int run_probe_plan(const ProbeArgs& a) {
  const auto loaded = read_checked_plan(a.uri);
  if (!loaded.ok()) {
    for (const auto& d : loaded.diagnostics) fmt::print(stderr, "{}\n", d.format());
    fmt::print(stderr, "{}: {} problem(s); fix them (hilstand validate) and probe again (nothing was probed)\n", a.uri,
               loaded.diagnostics.size());
    return kExitBadInput;
  }
  ProbeOptions options;
  options.sim_executable = a.sim.empty() ? default_sim_path() : a.sim;
  options.click_relays = a.click_relays;
  options.timeout = std::chrono::milliseconds(a.timeout_ms);
  options.attempts = a.attempts;
  std::set<std::string> seen;
  bool all_ok = true;
  macnet::Json report = macnet::Json::array();
  for (const auto& e : loaded.value->experiments) {
    if (!seen.insert(stand_key(e)).second) continue;  // each distinct stand once
    const StandProbe p = probe_stand(e, options);
    all_ok = all_ok && p.ok();
    if (a.json) {
      macnet::Json checks = macnet::Json::array();
      for (const auto& c : p.checks) {
        checks.push_back({{"level", to_string(c.level)}, {"device", c.device}, {"what", c.what}, {"fix", c.fix}});
      }
      const auto& k = p.cycler_counters;
      report.push_back({{"experiment", p.experiment},
                        {"stand", p.identity},
                        {"ok", p.ok()},
                        {"checks", checks},
                        {"cycler_link", {{"requests_sent", k.requests_sent},
                                         {"replies_matched", k.replies_matched},
                                         {"foreign_id_replies_accepted", k.foreign_id_replies_accepted},
                                         {"stale_replies_dropped", k.stale_replies_dropped},
                                         {"bad_frames_dropped", k.bad_frames_dropped},
                                         {"timeouts", k.timeouts},
                                         {"reconnects", k.reconnects},
                                         {"closed_by_peer", k.closed_by_peer}}}});
      continue;
    }
    fmt::print("experiment {}\nstand {}\n", p.experiment, p.identity);
    for (const auto& c : p.checks) {
      fmt::print("{:<4} {}: {}\n", to_string(c.level), c.device, c.what);
      if (!c.fix.empty()) fmt::print("     fix: {}\n", c.fix);
    }
    fmt::print("{}\n", link_counters(p.cycler_counters));
    const auto fails = std::count_if(p.checks.begin(), p.checks.end(),
                                     [](const ProbeCheck& c) { return c.level == ProbeLevel::kFail; });
    const auto warns = std::count_if(p.checks.begin(), p.checks.end(),
                                     [](const ProbeCheck& c) { return c.level == ProbeLevel::kWarn; });
    fmt::print("{}: {} failed, {} warning(s)\n\n", p.ok() ? "ready" : "NOT READY", fails, warns);
  }
  if (a.json) fmt::print("{}\n", report.dump(2));
  return all_ok ? kExitOk : kExitFailure;
}

int run_probe(const ProbeArgs& a) {
  if (is_plan_file(a.uri)) return run_probe_plan(a);
  macnet::ClientOptions options;
  options.reply_timeout = std::chrono::milliseconds(a.timeout_ms);
  options.reconnect.max_attempts = a.attempts;
  options.reconnect.connect_timeout = std::chrono::milliseconds(a.timeout_ms);
  options.reconnect.first_wait = std::chrono::milliseconds(100);
  // A serial gateway to a Maccor runs at whatever it is set to; 115200 8N1 unless the URI says.
  transport::SerialSettings serial;
  serial.baud = 115200;
  macnet::MacNetClient client(transport::make_stream(a.uri, serial), [] { return std::chrono::steady_clock::now(); },
                              options);
  const auto info = client.system_info();
  if (!info.ok()) {
    fmt::print(stderr,
               "hilstand probe: no cycler answered at {} ({}): {}\n"
               "  check the address and port (MacNet JSON is MacNet_JSON_Port, 57570 by default) and that the "
               "cycler or hilstand-sim is running\n",
               a.uri, macnet::to_string(info.status), info.message);
    return kExitFailure;
  }
  const auto& s = info.value;
  fmt::print("cycler {}\n  SystemID {}  SystemType {}  ControllerBoards {}  TestChannels {}  AuxBoards {}  "
             "AuxChannels {}\n",
             a.uri, s.system_id, s.system_type, s.controller_boards, s.test_channels, s.aux_boards, s.aux_channels);
  int failures = 0;
  for (int c = 0; c < s.test_channels; ++c) {
    // An experiment's `channel` counts from 1; MacNet's Chan from 0. Both, labelled.
    const std::string channel = fmt::format("channel {} (MacNet Chan {})", c + 1, c);
    const auto rd = client.channel_readings(c);
    if (!rd.ok()) {
      fmt::print("{}: no readings ({}): {}\n", channel, macnet::to_string(rd.status), rd.message);
      ++failures;
      continue;
    }
    const auto& r = rd.value;
    fmt::print("{}: Stat {} RF1 {} RF2 {}  TestTime {:.1f} s  StepTime {:.1f} s  Current {:.3f} A  "
               "Voltage {:.3f} V  Capacity {:.4f} Ah  Energy {:.3f} Wh  TesterTime {}\n",
               channel, r.stat, r.rf1, r.rf2, r.test_time_s, r.step_time_s, r.current_a, r.voltage_v, r.capacity_ah,
               r.energy_wh, r.tester_time);
    const auto aux = client.aux_readings(c);
    if (!aux.ok()) {
      fmt::print("  aux: none ({})\n", aux.message);
      continue;
    }
    std::string values;
    for (double v : aux.value.values) values += fmt::format(" {:.4f}", v);
    fmt::print("  aux ({}):{}\n", aux.value.values.size(), values);
  }
  fmt::print("{}\n", link_counters(client.counters()));
  return failures == 0 ? kExitOk : kExitFailure;
}

}  // namespace

void add_probe(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<ProbeArgs>();
  CLI::App* cmd = app.add_subcommand(
      "probe", "Ask a cycler (real or hilstand-sim) what it is and what it reads, or check an experiment's stand");
  cmd->add_option("target", args->uri,
                  "tcp://HOST:PORT or serial:///dev/DEVICE?baud=N, or an experiment or campaign file (.toml)")
      ->required();
  cmd->add_flag("--click-relays", args->click_relays,
                "With a file: close each relay alone for a moment and check the current it draws");
  cmd->add_flag("--json", args->json, "With a file: the checks as JSON");
  cmd->add_option("--sim", args->sim, "The hilstand-sim executable (default: beside hilstand)");
  cmd->add_option("--timeout-ms", args->timeout_ms, "Reply and connect timeout per attempt")
      ->check(CLI::Range(10, 60000))
      ->capture_default_str();
  cmd->add_option("--attempts", args->attempts, "Connect attempts before giving up")
      ->check(CLI::Range(1, 20))
      ->capture_default_str();
  cmd->callback([args, &exit_code] { exit_code = run_probe(*args); });
}

}  // namespace hilstand::cli
