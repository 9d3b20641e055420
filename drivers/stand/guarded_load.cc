#include "stand/guarded_load.h"

#include <unistd.h>

#include <fmt/format.h>

#include <chrono>

#include "guard/guardian.h"
#include "guard/guardian_process.h"
#include "transport/byte_stream.h"

namespace hilstand {

bool wants_guardian(const StandLinks& links, const GuardianOptions& options) {
  return !options.executable.empty() && !links.sim && (!links.relay_uri.empty() || links.eload);
}

std::unique_ptr<guard::GuardianProcess> start_guardian(const experiments::Experiment& e, const StandLinks& links,
                                                       const GuardianOptions& options, std::int64_t run_id) {
  guard::GuardianConfig c;
  if (!links.relay_uri.empty()) {
    c.relay_uri = links.relay_uri;
    // A serial line takes one client: the guardian is it, and offers the controller a line of its own.
    c.relay_proxy = transport::parse_link_uri(links.relay_uri).kind == transport::LinkUri::Kind::kSerial;
    for (const auto& ch : links.bank.channels) {
      c.relay_channels.push_back(ch.channel);
      c.relay_ohms.push_back(ch.resistance_ohm);
    }
  }
  if (links.eload) {
    c.eload_uri = links.eload_uri;
    c.eload_min_ohm = links.eload_config.min_resistance_ohm;
    c.eload_max_ohm = links.eload_config.max_resistance_ohm;
  }
  c.cycler_uri = links.cycler_uri;
  c.cycler_chan = e.stand.channel - 1;
  c.stop_cycler = !e.safety.play_on_controller_loss;
  c.stand = fmt::format("cycler {} channel {}", e.stand.cycler_uri, e.stand.channel);
  c.run_id = run_id;
  const auto now = std::chrono::system_clock::now().time_since_epoch();
  c.record_path = (std::filesystem::path(options.records_dir) /
                   fmt::format("guardian-{:020d}-{}.txt", std::chrono::duration_cast<std::chrono::microseconds>(now).count(),
                               ::getpid()))
                      .string();
  guard::check(c);
  return std::make_unique<guard::GuardianProcess>(options.executable, guard::guardian_args(c));
}

void GuardedLoad::check_guardian() {
  if (auto why = guardian_.lost()) throw DeviceError("guardian", *why);
}

void GuardedLoad::connect(double resistance_ohm) {
  check_guardian();
  inner_.connect(resistance_ohm);
}

void GuardedLoad::keep_alive() {
  check_guardian();
  inner_.keep_alive();
}

}  // namespace hilstand
