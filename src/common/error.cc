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

std::string excerpt(std::string_view text, std::size_t max_chars) {
  std::string out;
  std::size_t shown = 0;
  for (; shown < text.size() && out.size() < max_chars; ++shown) {
    const auto c = static_cast<unsigned char>(text[shown]);
    if (c == '\\') {
      out += "\\\\";
    } else if (c >= 0x20 && c < 0x7f) {
      out += static_cast<char>(c);
    } else {
      out += fmt::format("\\x{:02x}", c);
    }
  }
  if (shown < text.size()) out += fmt::format("... ({} bytes)", text.size());
  return out;
}

InputError::InputError(std::string file, std::int64_t line, std::string what)
    : std::runtime_error(format_location(file, line, what)), file_(std::move(file)), line_(line) {}

}  // namespace hilstand
