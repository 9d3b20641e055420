#include "transport/pty.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <termios.h>

#include <fmt/format.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <stdexcept>

namespace hilstand::transport {

Pty open_pty() {
  Pty p;
  p.master.reset(::posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC));
  if (!p.master || ::grantpt(p.master.get()) != 0 || ::unlockpt(p.master.get()) != 0) {
    throw std::runtime_error(fmt::format("cannot create a pseudo-terminal (posix_openpt): {}", std::strerror(errno)));
  }
  const char* name = ::ptsname(p.master.get());
  if (name == nullptr) throw std::runtime_error(fmt::format("ptsname: {}", std::strerror(errno)));
  p.path = name;
  if (::chmod(p.path.c_str(), 0600) != 0) {
    throw std::runtime_error(fmt::format("cannot restrict {} to its owner: {}", p.path, std::strerror(errno)));
  }
  p.slave_keepalive.reset(::open(p.path.c_str(), O_RDWR | O_NOCTTY | O_CLOEXEC));
  if (!p.slave_keepalive) throw std::runtime_error(fmt::format("cannot open {}: {}", p.path, std::strerror(errno)));
  termios t{};
  ::tcgetattr(p.slave_keepalive.get(), &t);
  ::cfmakeraw(&t);
  ::tcsetattr(p.slave_keepalive.get(), TCSANOW, &t);
  return p;
}

}  // namespace hilstand::transport
