#include "common/error.h"

#include <fmt/format.h>

namespace hilstand {
namespace {
std::string format_location(const std::string& file, std::int64_t line, const std::string& what) {
  if (file.empty()) return what;
  if (line <= 0) return fmt::format("{}: {}", file, what);
  return fmt::format("{}:{}: {}", file, line, what);
}
}  // namespace

InputError::InputError(std::string file, std::int64_t line, std::string what)
    : std::runtime_error(format_location(file, line, what)), file_(std::move(file)), line_(line) {}

}  // namespace hilstand
