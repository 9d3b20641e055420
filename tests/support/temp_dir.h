#pragma once
// A fresh directory under the system temp dir, removed with everything in it
// when the test ends (kept when HILSTAND_KEEP_TEMP is set, to look at what a
// failing test left).

#include <stdlib.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <string>
#include <string_view>

namespace hilstand::testing {

class TempDir {
 public:
  // `prefix` names the directory (/tmp/<prefix>-XXXXXX), so a leftover says whose it is.
  explicit TempDir(std::string_view prefix = "hilstand-test") {
    std::string pattern = (std::filesystem::temp_directory_path() / (std::string(prefix) + "-XXXXXX")).string();
    if (::mkdtemp(pattern.data()) == nullptr) throw std::filesystem::filesystem_error("mkdtemp", pattern, {});
    path_ = pattern;
  }
  ~TempDir() {
    std::error_code ec;
    if (!std::getenv("HILSTAND_KEEP_TEMP")) std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;

  const std::filesystem::path& path() const { return path_; }
  std::string file(const std::string& name) const { return (path_ / name).string(); }
  // Writes `text` to the file `name` in the directory and returns its path.
  std::string write(const std::string& name, const std::string& text) const {
    std::ofstream(file(name), std::ios::binary) << text;
    return file(name);
  }

 private:
  std::filesystem::path path_;
};

}  // namespace hilstand::testing
