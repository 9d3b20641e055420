#pragma once
// Where a command writes its table: a file given with --out, or standard output.

#include <fstream>
#include <iostream>
#include <ostream>
#include <string>

#include "common/error.h"

namespace hilstand::cli {

class Output {
 public:
  explicit Output(const std::string& path) {
    if (path.empty() || path == "-") return;
    file_.open(path, std::ios::binary | std::ios::trunc);
    if (!file_) throw InputError(path, 0, "cannot open output file for writing");
  }
  std::ostream& stream() { return file_.is_open() ? static_cast<std::ostream&>(file_) : std::cout; }

 private:
  std::ofstream file_;
};

}  // namespace hilstand::cli
