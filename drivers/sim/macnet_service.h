#pragma once
// The simulated cycler's MacNet JSON-RPC service: one parsed request in, one
// reply out, acting on the rig. No I/O: the server frames bytes with
// macnet/codec.h and calls handle(). Also answers the simulator-only method
// "hilstand.sim" (virtual time, faults, true state; drivers/sim/README.md).

#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "maccor/procedure_file.h"
#include "macnet/codec.h"
#include "macnet/waveform.h"
#include "sim/rig.h"

namespace hilstand::sim {

inline constexpr const char* kSimMethod = "hilstand.sim";
// Longest a single Advance_s may be, so that one request stays bounded in time.
inline constexpr double kMaxAdvanceS = 3600.0;
// Largest file "hilstand.sim" Upload takes (in parts of a request each).
inline constexpr std::size_t kMaxUploadBytes = 64 * 1024 * 1024;

struct ServiceOptions {
  bool virtual_time = false;
  // TesterTime of rig time 0. With virtual time a fixed date keeps replies
  // identical from run to run.
  std::chrono::system_clock::time_point tester_epoch{};
  // The simulated tester's Maccor folder: (6,2) looks for Procedur/NAME.000
  // and the WAVEFORM/*.MWF it plays there when nothing was uploaded.
  std::string maccor_dir;
};

class MacNetService {
 public:
  MacNetService(SimRig& rig, ServiceOptions options) : rig_(rig), options_(options) {}

  // The reply to one request. In real-time mode the caller advances the rig to
  // the wall clock first; in virtual time only "hilstand.sim" Advance_s moves it.
  macnet::Reply handle(const macnet::Request& request, WallClock::time_point wall_now);

  // The reply to bytes that did not parse (JSON-RPC error with the id recovered, if any).
  static std::string error_reply(const macnet::Json& id, const macnet::RpcError& error) {
    return macnet::encode_error(id, error);
  }

  bool virtual_time() const { return options_.virtual_time; }
  std::string tester_time(double rig_time_s) const;  // ISO-8601, second resolution

 private:
  macnet::Reply macnet(const macnet::Request& request, WallClock::time_point wall_now);
  // One MacNet function class each (1 system, 4 readings, 6 control), into
  // the reply `r`; false for a function number the class does not have.
  bool system_function(const macnet::Function& f, macnet::Json& r);
  bool reading_function(const macnet::Function& f, const macnet::Json& p, macnet::Json& r,
                        WallClock::time_point wall_now);
  bool control_function(const macnet::Function& f, const macnet::Json& p, macnet::Json& r,
                        WallClock::time_point wall_now);
  // (6,2): its Result. A procedure of steps ignores the end entries the active ignore_end faults name.
  int start_test(SimChannel& ch, const macnet::Json& p, double now_s, WallClock::time_point wall_now);
  SimChannel& channel_of(const macnet::Function& f);              // ParamError for a missing or bad Chan
  macnet::Reply sim(const macnet::Request& request, WallClock::time_point wall_now);
  // Brief: the clock and counters only, without every channel and relay.
  macnet::Json sim_state(WallClock::time_point wall_now, bool brief = false) const;

  macnet::Json upload(const macnet::Json& u);
  // The waveform procedure `name` plays, from the uploads or the Maccor folder; nullptr when there is none.
  const std::vector<macnet::WaveformRow>* find_procedure(const std::string& name);

  SimRig& rig_;
  ServiceOptions options_;
  // What "hilstand.sim" Upload put on the simulated tester, by name: its
  // C:\\Maccor\\Procedur and WAVEFORM folders.
  // A procedure's text taken into the tester's folder: a one-step FastWave
  // procedure (procedures_) or one of steps (step_procedures_). The reason it
  // is refused, or empty.
  std::string take_procedure(const std::string& name, const std::string& text);
  std::map<std::string, std::string> procedures_;
  std::map<std::string, std::shared_ptr<const maccor::ProcedureFile>> step_procedures_;
  std::map<std::string, std::vector<macnet::WaveformRow>> waveforms_;
  std::map<std::string, std::string> partial_;  // uploads in parts ("Kind/Name"), until Final
  // foreign_id fault: the ids of its replies count from here, far from any client's.
  static constexpr std::int64_t kForeignIdBase = 1000000;
  std::int64_t foreign_ids_sent_ = 0;
};

}  // namespace hilstand::sim
