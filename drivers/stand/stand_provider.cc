#include "stand/stand_provider.h"

#include <fmt/format.h>

#include <chrono>
#include <filesystem>
#include <map>
#include <optional>
#include <stdexcept>
#include <vector>

#include "common/error.h"
#include "macnet/client.h"
#include "process/sim_process.h"
#include "eload/electronic_load.h"
#include "guard/guardian_process.h"
#include "relay/relay_bank.h"
#include "sim/rig_file.h"
#include "stand/eload_parasitic_load.h"
#include "stand/macnet_stand.h"
#include "stand/stand_links.h"
#include "stand/steady_pacer.h"
#include "transport/byte_stream.h"

namespace hilstand {
namespace {

macnet::ClientOptions client_options() {
  macnet::ClientOptions o;
  o.reconnect.max_attempts = 5;
  // A run talks to the cycler every 100 ms: a connection closed within half a
  // second of the last traffic was dropped, and the run must know (its relays
  // fail open; it ends, or with --reconnect resumes and records it). A server
  // closing links idle longer (between runs, say) is reconnected quietly.
  o.closed_in_use_within = std::chrono::milliseconds(500);
  return o;
}

// The MacNet client, relay bank and pacers of one run, over the links of
// open_stand_links. Members are destroyed in reverse: the electronic load (input
// off), the relay bank (which opens its relays) and the client before the simulator.
class MacNetOpenStand : public OpenStand {
 public:
  MacNetOpenStand(const experiments::Experiment& e, StandLinks links, std::string sim_executable,
                  GuardianOptions guardian)
      : experiment_(e),
        links_(std::move(links)),
        sim_executable_(std::move(sim_executable)),
        guardian_options_(std::move(guardian)),
        client_(transport::make_stream(links_.cycler_uri), now_fn(), client_options()),
        cycler_(client_, e.stand.channel - 1, e.battery.packs.size(), !links_.virtual_time),
        virtual_pacer_(client_, virtual_clock_, std::chrono::milliseconds(100)) {
    cycler_.set_waveform_delivery(links_.waveforms);
    // A simulated rig always has its relay board: opened at connect even when
    // the electronic load is the parasitic load, so no relay is left closed.
    if (!links_.relay_uri.empty()) {
      bank_.emplace(transport::make_stream(links_.relay_uri, transport::SerialSettings{}), links_.bank);
    }
    if (links_.eload) {
      eload::ElectronicLoadOptions o;
      o.now = [this] { return links_.virtual_time ? virtual_clock_.now() : std::chrono::steady_clock::now(); };
      eload_.emplace(transport::make_stream(links_.eload_uri), links_.eload_config, o);
      eload_load_.emplace(*eload_);
    } else {
      relay_load_.emplace(*bank_);
    }
  }

  const std::string& identity() const override { return links_.identity; }
  // One decision: the stand is real time unless it is a simulated rig run in virtual time.
  bool real_time() const override { return !links_.virtual_time; }

  void run_begun(std::int64_t run_id) override { run_id_ = run_id; }

  std::optional<std::string> connect() override {
    // The guardian first: it holds its own links before the controller
    // energises anything, and opens every relay if the controller dies.
    if (wants_guardian(links_, guardian_options_)) {
      try {
        guardian_ = start_guardian(experiment_, links_, guardian_options_, run_id_);
      } catch (const std::exception& ex) {
        return fmt::format("guardian: {}", ex.what());
      }
      // A board that takes one client (a serial line) has the guardian as that
      // client: the controller's relay commands go through the line it offers.
      if (bank_ && !guardian_->relay_proxy_uri().empty()) {
        relay_load_.reset();
        bank_.emplace(transport::make_stream(guardian_->relay_proxy_uri(), transport::SerialSettings{}), links_.bank);
        if (!eload_load_) relay_load_.emplace(*bank_);
      }
      guarded_load_.emplace(eload_load_ ? static_cast<ParasiticLoad&>(*eload_load_) : *relay_load_, *guardian_);
    }
    if (bank_) {
      const auto bank_connect = bank_->connect();
      if (!bank_connect.ok()) return fmt::format("relay bank {}: {}", links_.relay_uri, bank_connect.message);
    }
    if (eload_) {
      const auto r = eload_->connect();
      if (!r.ok()) return fmt::format("electronic load {}: {}", links_.eload_uri, r.message);
    }
    // The real-time schedule starts here, as the run is about to.
    if (real_time()) steady_pacer_.emplace(std::chrono::milliseconds(100));
    return std::nullopt;
  }
  Cycler& cycler() override { return cycler_; }
  ParasiticLoad& load() override {
    if (guarded_load_) return *guarded_load_;
    if (eload_load_) return *eload_load_;
    return *relay_load_;
  }
  Pacer& pacer() override {
    if (!real_time()) return virtual_pacer_;
    if (!steady_pacer_) throw std::logic_error("the stand's pacer was asked for before connect()");
    return *steady_pacer_;
  }
  void on_note(std::function<void(const std::string&)> note) override { cycler_.on_note(std::move(note)); }
  StandLinkCounters counters() const override {
    StandLinkCounters c;
    c.stale_replies_dropped = client_.counters().stale_replies_dropped;
    c.foreign_id_replies_accepted = client_.counters().foreign_id_replies_accepted;
    return c;
  }
  std::optional<std::string> post_mortem() override {
    if (!links_.sim || links_.sim->running()) return std::nullopt;
    return fmt::format("{} had exited (status {})", sim_executable_, links_.sim->stop());
  }
  void close() override {
    cycler_.on_note({});
    if (eload_) eload_->close();
    if (bank_) bank_->close();
    // The runner's stop has made the stand safe: the guardian exits.
    guarded_load_.reset();
    if (guardian_) guardian_->done();
    guardian_.reset();
    client_.close();
    if (links_.sim) links_.sim->stop();
  }

 private:
  macnet::NowFn now_fn() {
    if (links_.virtual_time) return [this] { return virtual_clock_.now(); };
    return [] { return std::chrono::steady_clock::now(); };
  }

  experiments::Experiment experiment_;
  StandLinks links_;
  std::string sim_executable_;
  GuardianOptions guardian_options_;
  std::int64_t run_id_ = 0;
  VirtualClock virtual_clock_;
  macnet::MacNetClient client_;
  MacNetCycler cycler_;
  std::optional<relay::RelayBank> bank_;
  std::optional<eload::ElectronicLoad> eload_;
  std::optional<RelayParasiticLoad> relay_load_;
  std::optional<ElectronicParasiticLoad> eload_load_;
  std::unique_ptr<guard::GuardianProcess> guardian_;
  std::optional<GuardedLoad> guarded_load_;
  SimVirtualPacer virtual_pacer_;
  std::optional<SteadyPacer> steady_pacer_;
};

}  // namespace

std::unique_ptr<OpenStand> MacNetStandProvider::open(const experiments::Experiment& e) {
  return std::make_unique<MacNetOpenStand>(e, open_stand_links(e, options_.sim_executable, options_.real_time),
                                           options_.sim_executable, options_.guardian);
}

}  // namespace hilstand

namespace hilstand {

struct MacNetParallelStands::Group {
  Group(std::string key_, StandLinks links_, std::optional<sim::RigConfig> rig_)
      : key(std::move(key_)),
        links(std::move(links_)),
        rig(std::move(rig_)),
        client(transport::make_stream(links.cycler_uri), now_fn(), client_options()),
        link(client),
        virtual_pacer(client, clock, std::chrono::milliseconds(100)) {}

  macnet::NowFn now_fn() {
    if (links.virtual_time) return [this] { return clock.now(); };
    return [] { return std::chrono::steady_clock::now(); };
  }

  std::string key;  // the rig file, or the cycler's URI
  StandLinks links;
  std::optional<sim::RigConfig> rig;  // a simulated rig's
  VirtualClock clock;
  macnet::MacNetClient client;
  MacNetTickLink link;
  SimVirtualPacer virtual_pacer;
  std::map<int, std::string> channels;     // in use: channel (1-based) -> experiment
  std::map<std::string, std::string> relay_links;  // hardware relay URIs in use -> experiment
};

namespace {

// One run's stand among parallel ones: its channel on the group's connection,
// its own relay-board link, the shared pacer.
class ParallelOpenStand : public OpenStand {
 public:
  ParallelOpenStand(MacNetParallelStands::Group& g, const experiments::Experiment& e, relay::RelayBankConfig bank,
                    std::string relay_uri, Pacer& pacer, GuardianOptions guardian)
      : experiment_(e),
        guardian_options_(std::move(guardian)),
        group_(g),
        experiment_name_(e.name),
        channel_(e.stand.channel),
        relay_uri_(std::move(relay_uri)),
        identity_(fmt::format("{}, channel {}", g.links.identity, e.stand.channel)),
        cycler_(g.client, e.stand.channel - 1, e.battery.packs.size(), !g.links.virtual_time),
        bank_config_(std::move(bank)),
        pacer_(pacer) {
    cycler_.set_tick_link(&g.link);
    cycler_.set_waveform_delivery(g.links.waveforms);
  }
  ~ParallelOpenStand() override { release(); }

  const std::string& identity() const override { return identity_; }
  bool real_time() const override { return !group_.links.virtual_time; }
  void run_begun(std::int64_t run_id) override { run_id_ = run_id; }
  std::optional<std::string> connect() override {
    StandLinks mine;  // this run's share of the group's links, as its guardian guards them
    mine.cycler_uri = group_.links.cycler_uri;
    mine.relay_uri = relay_uri_;
    mine.bank = bank_config_;
    if (!group_.links.sim && wants_guardian(mine, guardian_options_)) {
      try {
        guardian_ = start_guardian(experiment_, mine, guardian_options_, run_id_);
      } catch (const std::exception& ex) {
        return fmt::format("guardian: {}", ex.what());
      }
    }
    // The board's own line, or the guardian's in its place (a board that takes one client).
    const std::string& via = guardian_ && !guardian_->relay_proxy_uri().empty() ? guardian_->relay_proxy_uri() : relay_uri_;
    bank_.emplace(transport::make_stream(via, transport::SerialSettings{}), bank_config_);
    load_.emplace(*bank_);
    if (guardian_) guarded_.emplace(*load_, *guardian_);
    const auto r = bank_->connect();
    if (!r.ok()) return fmt::format("relay bank {}: {}", relay_uri_, r.message);
    return std::nullopt;
  }
  Cycler& cycler() override { return cycler_; }
  ParasiticLoad& load() override {
    if (guarded_) return *guarded_;
    if (!load_) throw std::logic_error("the stand's load was asked for before connect()");
    return *load_;
  }
  Pacer& pacer() override { return pacer_; }
  void on_note(std::function<void(const std::string&)> note) override { cycler_.on_note(std::move(note)); }
  StandLinkCounters counters() const override {
    // The connection's, shared with the other runs on it.
    StandLinkCounters c;
    c.stale_replies_dropped = group_.client.counters().stale_replies_dropped;
    c.foreign_id_replies_accepted = group_.client.counters().foreign_id_replies_accepted;
    return c;
  }
  std::optional<std::string> post_mortem() override {
    std::string cause = group_.links.post_mortem();
    if (cause.empty()) return std::nullopt;
    return cause;
  }
  void close() override {
    cycler_.on_note({});
    if (bank_) bank_->close();
    guarded_.reset();
    if (guardian_) guardian_->done();
    guardian_.reset();
    release();
  }

 private:
  void release() {
    auto it = group_.channels.find(channel_);
    if (it != group_.channels.end() && it->second == experiment_name_) group_.channels.erase(it);
    auto r = group_.relay_links.find(relay_uri_);
    if (r != group_.relay_links.end() && r->second == experiment_name_) group_.relay_links.erase(r);
  }

  experiments::Experiment experiment_;
  GuardianOptions guardian_options_;
  std::int64_t run_id_ = 0;
  MacNetParallelStands::Group& group_;
  std::string experiment_name_;
  int channel_;
  std::string relay_uri_;
  std::string identity_;
  MacNetCycler cycler_;
  relay::RelayBankConfig bank_config_;
  std::optional<relay::RelayBank> bank_;  // made at connect(): its line may be the guardian's
  std::optional<RelayParasiticLoad> load_;
  Pacer& pacer_;
  std::unique_ptr<guard::GuardianProcess> guardian_;
  std::optional<GuardedLoad> guarded_;
};

std::string group_key(const experiments::Experiment& e) {
  if (e.stand.kind != experiments::StandSpec::Kind::kSimulatedRig) return e.stand.cycler_uri;
  std::error_code ec;
  const auto canonical = std::filesystem::weakly_canonical(e.stand.rig_path, ec);
  return ec ? e.stand.rig_path : canonical.string();
}

}  // namespace

// One tick for every group: in real time one steady schedule, started at the
// first tick (after every run has prepared); in virtual time every simulator
// advanced once.
class MacNetParallelStands::SharedPacer : public Pacer {
 public:
  explicit SharedPacer(MacNetParallelStands& owner) : owner_(owner) {}
  std::chrono::nanoseconds wait_for_tick(long tick) override {
    if (owner_.real_time()) {
      if (!steady_) {
        steady_.emplace(std::chrono::milliseconds(100), std::chrono::nanoseconds(0));
        first_tick_ = tick - 1;
      }
      return steady_->wait_for_tick(tick - first_tick_);
    }
    for (auto& g : owner_.groups_) g->virtual_pacer.wait_for_tick(tick);
    return std::chrono::nanoseconds(0);
  }
  bool real_time() const override { return owner_.real_time(); }

 private:
  MacNetParallelStands& owner_;
  std::optional<SteadyPacer> steady_;
  long first_tick_ = 0;
};

MacNetParallelStands::MacNetParallelStands(MacNetStandOptions options)
    : options_(std::move(options)), pacer_(std::make_unique<SharedPacer>(*this)) {}

MacNetParallelStands::~MacNetParallelStands() = default;

Pacer& MacNetParallelStands::pacer() { return *pacer_; }

std::unique_ptr<OpenStand> MacNetParallelStands::open(const experiments::Experiment& e) {
  if (e.stand.load == experiments::StandSpec::Load::kElectronicLoad) {
    throw std::runtime_error(fmt::format("{}: [stand] load = \"eload\" cannot run in parallel yet; run it on its own "
                                         "(parallel = false)",
                                         e.name));
  }
  const std::string key = group_key(e);
  Group* group = nullptr;
  for (auto& g : groups_) {
    if (g->key == key) group = g.get();
  }
  if (!group) {
    std::optional<sim::RigConfig> rig;
    if (e.stand.kind == experiments::StandSpec::Kind::kSimulatedRig) rig = sim::load_rig_file(e.stand.rig_path);
    StandLinks links = open_stand_links(e, options_.sim_executable, options_.real_time);
    const bool paced = !links.virtual_time;
    if (real_time_ && *real_time_ != paced) {
      throw std::runtime_error(fmt::format("{} would be paced {} and the runs already open {}: runs in parallel share "
                                           "one clock (hardware is real time; a simulated rig is virtual unless "
                                           "--real-time)",
                                           links.identity, paced ? "in real time" : "in virtual time",
                                           *real_time_ ? "in real time" : "in virtual time"));
    }
    real_time_ = paced;
    groups_.push_back(std::make_unique<Group>(key, std::move(links), std::move(rig)));
    group = groups_.back().get();
  }
  if (auto busy = group->channels.find(e.stand.channel); busy != group->channels.end()) {
    throw std::runtime_error(fmt::format("channel {} of {} is running {}: two runs cannot share a channel",
                                         e.stand.channel, group->links.identity, busy->second));
  }
  relay::RelayBankConfig bank;
  std::string relay_uri;
  if (group->rig) {
    const auto channel = static_cast<std::size_t>(e.stand.channel - 1);
    if (channel >= group->rig->channels.size()) {
      throw InputError(e.path, 0, fmt::format("[stand] channel {}: the rig {} has {} channel(s)", e.stand.channel,
                                              e.stand.rig_path, group->rig->channels.size()));
    }
    for (const auto& r : group->rig->channels[channel].relays) bank.channels.push_back({r.relay, r.resistance_ohm});
    relay_uri = group->links.relay_uri;  // the simulator's board takes a connection per run
    // What a simulator of its own, started with the experiment's seed, has on the channel.
    const auto renewed = group->client.call(
        "hilstand.sim", macnet::Json{{"Renew", {{"Chan", e.stand.channel - 1}, {"Seed", e.seed}}}, {"Brief", true}});
    if (!renewed.ok()) {
      throw std::runtime_error(fmt::format("{}: renewing channel {} for {}: {}", group->links.identity,
                                           e.stand.channel, e.name, renewed.message));
    }
  } else {
    for (const auto& r : e.stand.relay_bank) bank.channels.push_back({r.relay, r.resistance_ohm});
    relay_uri = e.stand.relay_uri;
    // A board on a serial port takes one link: two runs cannot both open it.
    // (One on TCP may take a connection per run, as hilstand-sim's does; one
    // that does not refuses the second, and that run fails to connect, saying so.)
    if (auto busy = group->relay_links.find(relay_uri);
        busy != group->relay_links.end() && relay_uri.rfind("serial:", 0) == 0) {
      throw std::runtime_error(fmt::format("the relay board {} is {}'s: a board on a serial port takes one link, and "
                                           "each run in parallel needs its own (or run them one after another)",
                                           relay_uri, busy->second));
    }
  }
  auto stand = std::make_unique<ParallelOpenStand>(*group, e, std::move(bank), relay_uri, *pacer_, options_.guardian);
  group->channels[e.stand.channel] = e.name;
  if (!group->rig && relay_uri.rfind("serial:", 0) == 0) group->relay_links[relay_uri] = e.name;
  return stand;
}

}  // namespace hilstand
