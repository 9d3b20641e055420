#pragma once
// Public data kept beside the repository, never in it (../shared/data: CI
// has it). A test that reads a file from there skips, saying so, when it is
// absent:
//   const auto path = shared_data("nasa-playback/PlaybackScn2Constant.txt");
//   if (!path) GTEST_SKIP() << absent("nasa-playback/PlaybackScn2Constant.txt");

#include <sys/stat.h>

#include <optional>
#include <string>

namespace hilstand::testing {

inline std::string shared_data_path(const std::string& relative) {
  return std::string(HILSTAND_SHARED_DATA_DIR) + "/" + relative;
}

inline std::optional<std::string> shared_data(const std::string& relative) {
  const std::string path = shared_data_path(relative);
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return std::nullopt;
  return path;
}

inline std::string absent(const std::string& relative) {
  return shared_data_path(relative) + " is absent (public data beside the repository, not in it)";
}

// NASA's playback discharge of one 18650 cell at a constant 8 W, 1 Hz (nasa/GSAP,
// example/data/PlaybackScn2Constant.txt, NASA Open Source Agreement 1.3).
inline constexpr const char* kNasaPlayback = "nasa-playback/PlaybackScn2Constant.txt";

}  // namespace hilstand::testing
