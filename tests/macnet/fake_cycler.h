#pragma once
// A fake where the cycler would be: a thread that reads MacNet requests from a
// file descriptor (a TCP connection or a pseudo-terminal master) with the real
// codec, and answers as a script says. It records every request it parsed.

#include <atomic>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

#include "../transport/loopback.h"
#include "macnet/codec.h"

namespace hilstand::testing {

// Returns the bytes to send for a request (empty: no answer). index counts
// requests from 0 across connections.
using CyclerScript = std::function<std::string(const macnet::Request&, int index)>;

// A plausible answer for each function the client uses.
inline macnet::Json default_result(const macnet::Request& r) {
  using macnet::Json;
  Json res = r.params;
  const int fclass = r.params.value("FClass", 0);
  const int fnum = r.params.value("FNum", 0);
  if (fclass == 1 && fnum == 2) {
    res.update({{"SystemID", "MACCOR-4300"}, {"SystemType", 0}, {"ControllerBoards", 1}, {"TestChannels", 8},
                {"AuxBoards", 1}, {"AuxChannels", 16}});
  } else if (fclass == 4 && fnum == 7) {
    res.update({{"RF1", 2}, {"RF2", 128}, {"Stat", 2}, {"LastRecNum", 17}, {"Cycle", 1}, {"Step", 2},
                {"TestTime", 12.5}, {"StepTime", 2.5}, {"Capacity", 0.25}, {"Energy", 5.5}, {"Current", -30.0},
                {"Voltage", 22.2}, {"TesterTime", "2026-12-14T17:00:00.000"}});
  } else if (fclass == 4 && fnum == 4) {
    res.update({{"Len", 3}, {"AuxValues", {11.1, 11.05, -30.4}}});
  } else if (fclass == 6) {
    res["Result"] = 0;
  }
  return res;
}

inline std::string answer(const macnet::Request& r) { return macnet::encode_result(r.id, default_result(r)); }

class FakeCycler {
 public:
  explicit FakeCycler(CyclerScript script) : script_(std::move(script)) {}
  ~FakeCycler() { stop(); }

  // Serves connections accepted on listener one after another.
  void serve_tcp(TcpListener& listener) {
    thread_ = std::thread([this, &listener] {
      while (!stop_) {
        FdPeer peer = listener.accept(std::chrono::milliseconds(20));
        if (peer.valid()) serve(peer);
      }
    });
  }

  // Serves the master side of a pseudo-terminal.
  void serve_pty(PtyPair& pty) {
    thread_ = std::thread([this, &pty] { serve(pty.master()); });
  }

  void stop() {
    stop_ = true;
    if (thread_.joinable()) thread_.join();
  }

  std::vector<macnet::Request> requests() {
    std::lock_guard lock(mutex_);
    return requests_;
  }

 private:
  void serve(FdPeer& peer) {
    macnet::RequestFramer framer;
    std::string bytes;
    while (!stop_) {
      bytes.clear();
      if (!peer.read_some(bytes, std::chrono::milliseconds(20))) return;  // hung up
      framer.feed(bytes);
      for (auto f = framer.next(); f.status != macnet::FrameStatus::kNeedMore; f = framer.next()) {
        if (f.status != macnet::FrameStatus::kGood) continue;
        auto parsed = macnet::parse_request(f.text);
        if (!parsed.ok()) {
          peer.write_all(macnet::encode_error(parsed.id, parsed.error));
          continue;
        }
        int index = 0;
        {
          std::lock_guard lock(mutex_);
          index = static_cast<int>(requests_.size());
          requests_.push_back(*parsed.value);
        }
        const std::string out = script_(*parsed.value, index);
        if (!out.empty() && !peer.write_all(out)) return;
      }
    }
  }

  CyclerScript script_;
  std::atomic<bool> stop_{false};
  std::thread thread_;
  std::mutex mutex_;
  std::vector<macnet::Request> requests_;
};

}  // namespace hilstand::testing
