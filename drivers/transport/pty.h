#pragma once
// A pseudo-terminal whose slave end a client opens like a serial port
// (serial:///dev/pts/N): the simulator's relay board and cycler line, the
// guardian's relay proxy. The owner keeps a slave descriptor open itself, so
// a client closing and reopening the device does not hang the master up. The
// line is raw (bytes pass unchanged: no echo, no CR/LF translation) and the
// device is its owner's alone (mode 0600), as a serial port a stand is wired
// to would be.

#include <string>

#include "common/unique_fd.h"

namespace hilstand::transport {

struct Pty {
  UniqueFd master;           // the owner's end: what the client writes arrives here
  UniqueFd slave_keepalive;  // held open by the owner
  std::string path;          // the slave device, e.g. /dev/pts/3
};

// Throws std::runtime_error saying which step failed.
Pty open_pty();

}  // namespace hilstand::transport
