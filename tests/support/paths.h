#pragma once
// Where the tests find the built executables and the repository's files, and
// a whole file read as text.

#include <fstream>
#include <sstream>
#include <string>

namespace hilstand::testing {

inline std::string binary(const std::string& name) { return std::string(HILSTAND_BINARY_DIR) + "/bin/" + name; }
inline std::string source(const std::string& rel) { return std::string(HILSTAND_SOURCE_DIR) + "/" + rel; }

// The file's bytes; empty when it cannot be read.
inline std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

}  // namespace hilstand::testing
