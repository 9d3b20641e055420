// hilstand probe URI: is a cycler there, and what does it say? Prints the
// system information, then each channel's status, readings and aux inputs.
// Exits 1 with a message naming the URI when nothing answers within the timeout.

#include <fmt/format.h>

#include <chrono>
#include <memory>

#include "commands.h"
#include "macnet/client.h"
#include "transport/byte_stream.h"

namespace hilstand::cli {
namespace {

struct ProbeArgs {
  std::string uri;
  int timeout_ms = 1000;
  int attempts = 2;
};

int run_probe(const ProbeArgs& a) {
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
  return failures == 0 ? kExitOk : kExitFailure;
}

}  // namespace

void add_probe(CLI::App& app, int& exit_code) {
  auto args = std::make_shared<ProbeArgs>();
  CLI::App* cmd = app.add_subcommand("probe", "Ask a cycler (real or hilstand-sim) what it is and what it reads");
  cmd->add_option("uri", args->uri, "tcp://HOST:PORT or serial:///dev/DEVICE?baud=N")->required();
  cmd->add_option("--timeout-ms", args->timeout_ms, "Reply and connect timeout per attempt")
      ->check(CLI::Range(10, 60000))
      ->capture_default_str();
  cmd->add_option("--attempts", args->attempts, "Connect attempts before giving up")
      ->check(CLI::Range(1, 20))
      ->capture_default_str();
  cmd->callback([args, &exit_code] { exit_code = run_probe(*args); });
}

}  // namespace hilstand::cli
