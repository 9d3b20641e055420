#pragma once
// The runner's device roles (src/runner/stand.h) on real protocols: a MacNet
// cycler channel, a relay-board parasitic bank, and the virtual-time pacer
// that drives hilstand-sim's clock. The same code drives hardware and the
// simulated rig; only the pacer differs.

#include <chrono>
#include <functional>
#include <memory>
#include <string>

#include "macnet/client.h"
#include "macnet/waveform.h"
#include "relay/relay_bank.h"
#include "runner/runner.h"
#include "runner/stand.h"

namespace hilstand {

// A clock for the MacNet client's (6,8) throttle in virtual time: it moves only
// when the pacer advances the simulator.
class VirtualClock {
 public:
  macnet::TimePoint now() const { return epoch_ + elapsed_; }
  void advance(std::chrono::nanoseconds dt) { elapsed_ += dt; }

 private:
  macnet::TimePoint epoch_ = macnet::TimePoint{} + std::chrono::hours(1);
  std::chrono::nanoseconds elapsed_{0};
};

// The waveform and procedure files of a WaveformPlay, named by their content,
// with what the cycler would refuse (empty when it would take them).
struct WaveformFiles {
  std::string name;
  std::string mwf;        // the .MWF text
  std::string procedure;  // the .000 text
  std::size_t rows = 0;
  double duration_s = 0;
  std::vector<std::string> problems;
};
WaveformFiles waveform_files(const WaveformPlay& play, const macnet::WaveformLimits& limits);

// Where a waveform's files go before (6,2) starts them. MacNet itself cannot
// carry files to a Maccor, so on hardware they are copied to the tester's
// Maccor folder where it is mounted (kShare), or written for the operator to
// copy (kOperator); hilstand-sim takes them over "hilstand.sim" Upload.
struct WaveformDelivery {
  enum class Kind { kSimUpload, kShare, kOperator };
  Kind kind = Kind::kOperator;
  // kShare: the mounted C:\Maccor (files go to WAVEFORM/ and Procedur/ in it);
  // kOperator: the directory the files are written to.
  std::string dir = "hilstand-waveforms";
  macnet::WaveformLimits limits;
};

// The runner's cycler limits as MacNet (6,10) carries them (the power limits
// at the string's maximum voltage), and what an echo took differently: empty
// when every field came back as sent, else "VSafeMax asked 42.5 V, echoed 40 V; ...".
macnet::SafetyLimits macnet_limits(const CyclerLimits& limits);
std::string limits_not_taken(const macnet::SafetyLimits& asked, const macnet::SafetyLimits& echoed);

class MacNetCycler : public Cycler {
 public:
  // `channel` is 0-based, as on the wire. `packs` aux inputs carry the pack
  // voltages and the next one the battery current (the stand's wiring).
  MacNetCycler(macnet::MacNetClient& client, int channel, std::size_t packs, bool real_time);

  StandInfo identify() override;
  // First brings the channel to a known idle state (Stat 0) from whatever the
  // cycler reports: a test still active (another connection's, or ours before
  // a crash) is suspended (6,3) and reset (6,5); a suspended (the watchdog
  // after a crash), completed or faulted channel is reset. The runner has
  // opened every relay by then. What was found is reported through on_note.
  // Then programs the limits (6,10) and checks every field of the echo.
  void program_limits(const CyclerLimits& limits) override;
  // After a reconnect the channel may still run this test (Stat 2) or have
  // been suspended by its watchdog (Stat 3): it is continued, or resumed with
  // (6,4), since (6,7) refuses a channel in either state.
  DirectStart start_direct(double current_a) override;
  SetPointResult set_current(double current_a) override;
  StandReading read() override;
  // Suspends (6,3), the immediate stop; then resets (6,5), so the test is
  // closed and the next run's (6,7) finds the channel available.
  void output_off() override;
  bool reconnect() override;
  // Writes the waveform and its procedure, delivers them (set_waveform_delivery)
  // and starts them with (6,2). Checked first against what the cycler would
  // refuse; after a reconnect a test still playing is left to play.
  WaveformStarted start_waveform(const WaveformPlay& play) override;
  // The lab's procedure, delivered as a waveform's files are (its .000 alone)
  // and started with (6,2) under its own name.
  WaveformStarted start_procedure(const ProcedureDelivery& procedure) override;
  void set_waveform_delivery(WaveformDelivery d) { delivery_ = std::move(d); }

  // Notes for the run record (e.g. the state preparation found the channel in).
  void on_note(std::function<void(const std::string&)> note) { note_ = std::move(note); }

  // Channels sharing this cycler's connection in parallel runs (MacNetTickLink).
  TickLink* tick_link() override { return tick_link_; }
  void set_tick_link(TickLink* link) { tick_link_ = link; }
  int channel() const { return channel_; }
  // What a (6,8) reply means for the run (with `retry`, in real time one
  // refused for coming too soon is sent again once it may go, as
  // set_current does), and a (4,7) and (4,4) pair as a reading: the halves of
  // set_current() and read() that MacNetTickLink uses on replies it fetched
  // for many channels.
  SetPointResult set_point_taken(macnet::CallResult<int> reply, double current_a, bool retry = true);
  bool real_time() const { return real_time_; }
  StandReading reading_from(const macnet::CallResult<macnet::ChannelReadings>& ch,
                            const macnet::CallResult<macnet::AuxReadings>& aux) const;

 private:
  [[noreturn]] void fail(const std::string& what, macnet::CallStatus status, const std::string& message) const;
  void make_channel_idle();
  // A file for the tester: its kind for the simulator's Upload, its folder
  // under C:\Maccor, its name and extension there, its text.
  struct TesterFile {
    std::string kind, folder, name, extension;
    const std::string* text;
  };
  std::string deliver(const std::vector<TesterFile>& files);
  // Delivers `files` and starts procedure started.name with (6,2); after a
  // reconnect, says what the test still running (or not) is doing.
  WaveformStarted start_test(WaveformStarted started, const std::vector<TesterFile>& files, std::string_view comment);

  macnet::MacNetClient& client_;
  int channel_;
  std::size_t packs_;
  bool real_time_;
  bool started_ = false;  // this object's (6,7) or (6,2) was taken and the test not yet reset
  WaveformDelivery delivery_;
  std::function<void(const std::string&)> note_;
  TickLink* tick_link_ = nullptr;
};

// The channels of one MacNet connection, carried together each tick: every
// channel's set point in one pipelined batch, every channel's (4,7) and
// (4,4) in another, so a tick costs two round trips however many channels
// run. Each call's own error (a refused set point, a bad reply) stays in its
// call; a link that fails fails every call of the batch.
class MacNetTickLink : public TickLink {
 public:
  explicit MacNetTickLink(macnet::MacNetClient& client) : client_(client) {}
  void carry(const std::vector<TickCall*>& calls) override;

 private:
  macnet::MacNetClient& client_;
};

class RelayParasiticLoad : public ParasiticLoad {
 public:
  explicit RelayParasiticLoad(relay::RelayBank& bank) : bank_(bank) {}
  void connect(double resistance_ohm) override;
  void open_all() override;

 private:
  relay::RelayBank& bank_;
};

// Advances hilstand-sim's virtual clock by one tick per wait ("hilstand.sim"
// Advance_s), so a run goes as fast as the machine allows and replays identically.
class SimVirtualPacer : public Pacer {
 public:
  SimVirtualPacer(macnet::MacNetClient& client, VirtualClock& clock, std::chrono::nanoseconds period)
      : client_(client), clock_(clock), period_(period) {}
  std::chrono::nanoseconds wait_for_tick(long tick) override;
  bool real_time() const override { return false; }

 private:
  macnet::MacNetClient& client_;
  VirtualClock& clock_;
  std::chrono::nanoseconds period_;
};

}  // namespace hilstand
