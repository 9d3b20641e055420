#pragma once
// The guardian: a small process beside `hilstand run`, one per stand with a
// parasitic load (relay bank or electronic load). It shares nothing with the
// controller but a pipe: the controller holds the write end of the
// guardian's stdin, so when the controller dies in any way (SIGKILL, a crash,
// the OOM killer) the kernel closes it and the guardian reads end of file.
// It has its own link to each device, opened before the controller's. It
// does no analysis and no storage beyond one record file.
//
// The pipe's protocol, one line each, controller to guardian:
//   run ID     the run's id in the results store (for the record)
//   done       the run ended and its stop made the stand safe: exit, no record
//              (closing its links commands its relays open once more, as the
//              drivers always do; the stop has done it already)
// guardian to controller (its stdout): "ready" once every link is up (in
// proxy mode "ready relay-proxy URI", the line the controller is to open), or
// "error MESSAGE" and exit 1. End of file on it tells the controller that the
// guardian is gone (GuardianProcess::lost), and the controller stops the run.
//
// End of file without "done": every configured relay commanded open (the
// electronic load's input switched off), at once; then, with stop_cycler,
// the cycler channel suspended over a link of its own (MacNet), so a waveform
// that would play on without its controller stops. What it did goes to the
// record file (guard_record.h).
//
// Proxy mode (relay_proxy), for a board that takes one client, as a serial
// line does: the guardian is that client. It offers the controller a
// pseudo-terminal of its own (transport/pty.h) and passes on each relay
// command that arrives there for a relay of the bank; anything else is dropped
// and counted. A command the board does not take (its link lost) ends the
// guardian after it has opened every relay as on a lost controller: the
// controller sees its guardian gone and stops the run.

#include <chrono>
#include <cstdint>
#include <string>
#include <vector>

#include "guard/guard_record.h"

namespace hilstand::guard {

struct GuardianConfig {
  std::string relay_uri;              // the relay board; empty: none
  bool relay_proxy = false;           // the board takes one client: the controller goes through the guardian
  std::vector<int> relay_channels;    // every relay of the bank
  std::vector<double> relay_ohms;     // their resistors (the driver's configuration)
  std::string eload_uri;              // the electronic load; empty: none
  double eload_min_ohm = 0, eload_max_ohm = 0;
  std::string cycler_uri;             // for stop_cycler
  int cycler_chan = 0;                // MacNet Chan, 0-based
  bool stop_cycler = false;           // on_controller_loss = "stop"
  std::string record_path;            // where the record goes
  std::string stand;                  // the stand key, for the record
  std::int64_t run_id = 0;
  std::chrono::milliseconds connect_timeout{2000};
};

// Throws std::invalid_argument naming what is missing or inconsistent.
void check(const GuardianConfig& c);

// Runs the guardian until its controller ends: reads lines from control_fd,
// writes "ready" / "error ..." to status_fd. Returns the process exit status:
// 0 told "done", or acted and every command went out; 1 a link could not be
// opened at start; 3 acted but some command failed.
int run_guardian(GuardianConfig config, int control_fd, int status_fd);

}  // namespace hilstand::guard

namespace hilstand::guard {

// The command line of hilstand-guard for `c` (what its main parses back).
std::vector<std::string> guardian_args(const GuardianConfig& c);

}  // namespace hilstand::guard
