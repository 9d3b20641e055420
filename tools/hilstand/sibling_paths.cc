// The executables hilstand starts, found beside itself: hilstand-sim (run and
// probe, for a simulated rig) and hilstand-guard (run, one per guarded stand).

#include <filesystem>
#include <string>

#include "commands.h"

namespace hilstand::cli {
namespace {

std::string beside_self(const char* name) {
  std::error_code ec;
  const auto self = std::filesystem::read_symlink("/proc/self/exe", ec);
  return ec ? std::string(name) : (self.parent_path() / name).string();
}

}  // namespace

std::string default_sim_path() { return beside_self("hilstand-sim"); }
std::string default_guard_path() { return beside_self("hilstand-guard"); }

}  // namespace hilstand::cli
