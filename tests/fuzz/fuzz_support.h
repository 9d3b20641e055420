#pragma once
// What the file-reader fuzz targets share: a crash is a sanitizer report, a
// hang, or an exception other than the reader's own InputError; a working
// directory the inputs name other files in.

#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>
#include <system_error>

#include "common/error.h"

namespace hilstand::fuzz {

inline void check(bool ok) {
  if (!ok) __builtin_trap();
}

// Runs `parse`; InputError is the reader refusing the input (fine), anything
// else escaping is a bug in the reader and aborts with its message.
template <typename F>
void expect_only_input_errors(F&& parse) {
  try {
    parse();
  } catch (const InputError& e) {
    check(std::string_view(e.what()).size() > 0);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "uncaught exception (not InputError): %s\n", e.what());
    std::abort();
  }
}

// A copy of tests/fuzz/fixtures (the shipped experiment, battery, rig and
// flight-plan files, a trimmed current profile) as real directories of symlinks
// under /dev/shm, so a fuzzer can write its input beside them and the input's
// relative paths ("../profiles/...") find the shipped files. Removed on exit.
class WorkDir {
 public:
  explicit WorkDir(const std::string& name) {
    namespace fs = std::filesystem;
    std::error_code ec;
    const fs::path shm = fs::is_directory("/dev/shm", ec) ? fs::path("/dev/shm") : fs::temp_directory_path();
    root_ = shm / ("hilstand-fuzz-" + name + "-" + std::to_string(::getpid()));
    fs::remove_all(root_, ec);
    const fs::path fixtures(HILSTAND_FUZZ_FIXTURES);
    for (auto it = fs::recursive_directory_iterator(fixtures); it != fs::recursive_directory_iterator(); ++it) {
      const fs::path to = root_ / it->path().lexically_relative(fixtures);
      if (it->is_directory()) {
        fs::create_directories(to);
      } else {
        fs::create_directories(to.parent_path());
        fs::create_symlink(fs::canonical(it->path()), to);
      }
    }
  }
  ~WorkDir() {
    std::error_code ec;
    std::filesystem::remove_all(root_, ec);
  }
  WorkDir(const WorkDir&) = delete;
  WorkDir& operator=(const WorkDir&) = delete;

  std::string path(const std::string& relative) const { return (root_ / relative).string(); }

  // Writes `text` to `relative` (replacing it) and returns its full path.
  std::string write(const std::string& relative, std::string_view text) const {
    const std::string p = path(relative);
    std::ofstream out(p, std::ios::binary | std::ios::trunc);
    out.write(text.data(), static_cast<std::streamsize>(text.size()));
    check(static_cast<bool>(out));
    return p;
  }

 private:
  std::filesystem::path root_;
};

}  // namespace hilstand::fuzz
