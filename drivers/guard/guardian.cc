#include "guard/guardian.h"

#include <poll.h>
#include <signal.h>
#include <unistd.h>

#include <fmt/format.h>

#include <cerrno>
#include <cstring>
#include <memory>
#include <optional>
#include <stdexcept>

#include "eload/electronic_load.h"
#include "macnet/client.h"
#include "relay/relay_bank.h"
#include "relay/relay_codec.h"
#include "transport/byte_stream.h"
#include "transport/pty.h"

namespace hilstand::guard {
namespace {

void say(int fd, const std::string& line) {
  const std::string text = line + "\n";
  (void)!::write(fd, text.data(), text.size());
}

std::string join(const std::vector<int>& v) {
  std::string s;
  for (int x : v) {
    if (!s.empty()) s += ',';
    s += std::to_string(x);
  }
  return s;
}

double ms_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

// The devices the guardian holds, each on its own link, and in proxy mode
// the line it offers the controller in place of the board's.
struct Devices {
  std::optional<relay::RelayBank> bank;
  std::optional<eload::ElectronicLoad> load;
  std::optional<transport::Pty> proxy;
  relay::RelayDecoder from_controller;
  std::size_t dropped_commands = 0;  // for relays not in the bank
};

std::optional<std::string> open_devices(const GuardianConfig& c, Devices& d) {
  if (!c.relay_uri.empty()) {
    relay::RelayBankConfig bank;
    for (std::size_t i = 0; i < c.relay_channels.size(); ++i) bank.channels.push_back({c.relay_channels[i], c.relay_ohms[i]});
    relay::RelayBankOptions o;
    o.write_timeout = std::chrono::milliseconds(200);
    o.reconnect.max_attempts = 3;
    o.reconnect.first_wait = std::chrono::milliseconds(20);
    o.reconnect.connect_timeout = c.connect_timeout;
    d.bank.emplace(transport::make_stream(c.relay_uri, transport::SerialSettings{}), bank, o);
    if (const auto r = d.bank->connect(); !r.ok()) return fmt::format("relay board {}: {}", c.relay_uri, r.message);
    if (c.relay_proxy) d.proxy.emplace(transport::open_pty());
  }
  if (!c.eload_uri.empty()) {
    eload::ElectronicLoadConfig lc;
    lc.min_resistance_ohm = c.eload_min_ohm;
    lc.max_resistance_ohm = c.eload_max_ohm;
    eload::ElectronicLoadOptions o;
    o.reply_timeout = std::chrono::milliseconds(300);
    o.reconnect.max_attempts = 3;
    o.reconnect.first_wait = std::chrono::milliseconds(20);
    o.reconnect.connect_timeout = c.connect_timeout;
    d.load.emplace(transport::make_stream(c.eload_uri), lc, o);
    if (const auto r = d.load->connect(); !r.ok()) return fmt::format("electronic load {}: {}", c.eload_uri, r.message);
  }
  return std::nullopt;
}

// The controller is gone: make the stand safe, then say what was done.
GuardRecord act(const GuardianConfig& c, Devices& d) {
  const auto t0 = std::chrono::steady_clock::now();
  GuardRecord rec;
  rec.run_id = c.run_id;
  rec.stand = c.stand;
  rec.lost_at = utc_now_iso();
  rec.ok = true;
  std::vector<std::string> did;
  if (d.bank) {
    const auto r = d.bank->open_all();  // on a lost link: reconnects and opens every relay
    if (r.ok()) {
      did.push_back(fmt::format("commanded relays {} open", join(c.relay_channels)));
    } else {
      rec.ok = false;
      did.push_back(fmt::format("could not command relays {} open ({})", join(c.relay_channels), r.message));
    }
  }
  if (d.load) {
    const auto r = d.load->input_off();
    if (r.ok()) {
      did.push_back("switched the electronic load's input off (read back)");
    } else {
      rec.ok = false;
      did.push_back(fmt::format("could not switch the electronic load's input off ({})", r.message));
    }
  }
  rec.open_ms = ms_since(t0);
  if (c.stop_cycler) {
    macnet::ClientOptions o;
    o.reply_timeout = std::chrono::milliseconds(1000);
    o.reconnect.max_attempts = 3;
    o.reconnect.connect_timeout = c.connect_timeout;
    macnet::MacNetClient client(transport::make_stream(c.cycler_uri), [] { return std::chrono::steady_clock::now(); }, o);
    const auto s = client.suspend(c.cycler_chan);
    // Result 2: not active, the test had already ended (its watchdog, a limit).
    if (s.ok() || (s.status == macnet::CallStatus::kRejected && s.result_code == 2)) {
      did.push_back(fmt::format("suspended cycler channel {} (MacNet Chan {})", c.cycler_chan + 1, c.cycler_chan));
    } else {
      rec.ok = false;
      did.push_back(fmt::format("could not suspend cycler channel {} ({})", c.cycler_chan + 1, s.message));
    }
    client.close();
  } else if (!c.cycler_uri.empty()) {
    did.push_back("left the cycler channel playing (on_controller_loss = \"play_on\")");
  }
  for (const auto& s : did) {
    if (!rec.action.empty()) rec.action += "; ";
    rec.action += s;
  }
  return rec;
}

// What the controller wrote on the proxy line, passed on to the board; false
// when the board did not take a command (`why` says which and why).
bool pass_on(Devices& d, std::string& why) {
  char buf[256];
  const ssize_t n = ::read(d.proxy->master.get(), buf, sizeof buf);
  if (n <= 0) return true;  // EAGAIN or EINTR: nothing yet
  d.from_controller.feed(std::string_view(buf, static_cast<std::size_t>(n)));
  while (const auto cmd = d.from_controller.next()) {
    const auto r = d.bank->set_relay(cmd->channel, cmd->closed);
    if (r.status == relay::LoadStatus::kNoCombination) {
      ++d.dropped_commands;
      fmt::print(stderr, "hilstand-guard: dropped a command for relay {}: {}\n", cmd->channel, r.message);
    } else if (!r.ok()) {
      why = fmt::format("relay {} {}: {}", cmd->channel, cmd->closed ? "close" : "open", r.message);
      return false;
    }
  }
  return true;
}

}  // namespace

void check(const GuardianConfig& c) {
  if (c.relay_uri.empty() && c.eload_uri.empty()) throw std::invalid_argument("no device to guard: give --relay or --eload");
  if (!c.relay_uri.empty() && c.relay_channels.empty()) throw std::invalid_argument("--relay needs at least one --channel");
  if (c.relay_channels.size() != c.relay_ohms.size()) {
    throw std::invalid_argument("each --channel needs its --ohm (the same number of each)");
  }
  if (c.stop_cycler && c.cycler_uri.empty()) throw std::invalid_argument("--stop-cycler needs --cycler");
  if (c.relay_proxy && c.relay_uri.empty()) throw std::invalid_argument("--relay-proxy needs --relay");
  if (c.record_path.empty()) throw std::invalid_argument("--record is required");
}

int run_guardian(GuardianConfig config, int control_fd, int status_fd) {
  // A write to a controller that is gone must not kill the guardian; nor may
  // a terminal's Ctrl-C or hang-up, meant for the controller (which stops
  // the stand itself and then says "done").
  ::signal(SIGPIPE, SIG_IGN);
  ::signal(SIGINT, SIG_IGN);
  ::signal(SIGHUP, SIG_IGN);
  Devices devices;
  try {
    check(config);
    if (const auto why = open_devices(config, devices)) {
      say(status_fd, "error " + *why);
      return 1;
    }
  } catch (const std::exception& e) {
    say(status_fd, std::string("error ") + e.what());
    return 1;
  }
  say(status_fd, devices.proxy ? "ready relay-proxy serial://" + devices.proxy->path : std::string("ready"));

  std::string pending;
  std::string board_lost;  // proxy mode: why the board did not take a command
  for (;;) {
    pollfd p[2] = {{control_fd, POLLIN, 0}, {devices.proxy ? devices.proxy->master.get() : -1, POLLIN, 0}};
    const int n = ::poll(p, 2, -1);
    if (n < 0 && errno == EINTR) continue;
    if (n > 0 && (p[1].revents & POLLIN) != 0 && !pass_on(devices, board_lost)) break;
    if (n > 0 && (p[1].revents & (POLLHUP | POLLERR | POLLNVAL)) != 0) {  // its own slave end is held: not expected
      board_lost = "the proxy line hung up";
      break;
    }
    if (n > 0 && (p[0].revents & (POLLIN | POLLHUP | POLLERR)) == 0) continue;
    char buf[256];
    const ssize_t got = n > 0 ? ::read(control_fd, buf, sizeof buf) : -1;
    if (got < 0 && errno == EINTR) continue;
    if (got <= 0) break;  // end of file (or the pipe broken): the controller is gone
    pending.append(buf, static_cast<std::size_t>(got));
    for (auto nl = pending.find('\n'); nl != std::string::npos; nl = pending.find('\n')) {
      const std::string line = pending.substr(0, nl);
      pending.erase(0, nl + 1);
      if (line == "done") {
        // Safe by the controller's own stop. The drivers' destructors
        // command every relay open (the input off) once more as they close
        // their links: harmless, the stop has done it already.
        return 0;
      }
      if (line.rfind("run ", 0) == 0) config.run_id = std::atoll(line.c_str() + 4);
    }
  }
  GuardRecord rec = act(config, devices);
  if (!board_lost.empty()) {
    rec.ok = false;
    rec.action = fmt::format("the relay board did not take the controller's command ({}), so the guardian ended the "
                             "run: {}",
                             board_lost, rec.action);
  }
  if (!write_record(config.record_path, rec)) {
    fmt::print(stderr, "hilstand-guard: could not write {}: {}\n", config.record_path, std::strerror(errno));
  }
  fmt::print(stderr, "hilstand-guard: {}\n", describe(rec));
  return rec.ok ? 0 : 3;
}

}  // namespace hilstand::guard

namespace hilstand::guard {

std::vector<std::string> guardian_args(const GuardianConfig& c) {
  std::vector<std::string> a;
  if (!c.relay_uri.empty()) {
    a.insert(a.end(), {"--relay", c.relay_uri});
    if (c.relay_proxy) a.push_back("--relay-proxy");
    for (std::size_t i = 0; i < c.relay_channels.size(); ++i) {
      a.insert(a.end(), {"--channel", std::to_string(c.relay_channels[i]), "--ohm", fmt::format("{:.17g}", c.relay_ohms[i])});
    }
  }
  if (!c.eload_uri.empty()) {
    a.insert(a.end(), {"--eload", c.eload_uri, "--eload-min", fmt::format("{:.17g}", c.eload_min_ohm), "--eload-max",
                       fmt::format("{:.17g}", c.eload_max_ohm)});
  }
  if (!c.cycler_uri.empty()) a.insert(a.end(), {"--cycler", c.cycler_uri, "--chan", std::to_string(c.cycler_chan)});
  if (c.stop_cycler) a.push_back("--stop-cycler");
  a.insert(a.end(), {"--record", c.record_path, "--stand", c.stand, "--run", std::to_string(c.run_id)});
  return a;
}

}  // namespace hilstand::guard
