#include "common/fields.h"

#include <algorithm>
#include <charconv>

namespace hilstand {

std::string_view trim_blanks(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

std::string_view separator_name(Separator s) {
  switch (s) {
    case Separator::kComma: return "comma";
    case Separator::kTab: return "tab";
    case Separator::kBlanks: return "blank";
  }
  return "?";
}

void split_fields(std::string_view line, Separator sep, std::vector<std::string_view>& out) {
  out.clear();
  if (sep == Separator::kBlanks) {
    std::size_t i = 0;
    while (i < line.size()) {
      while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
      if (i >= line.size()) break;
      std::size_t j = i;
      while (j < line.size() && line[j] != ' ' && line[j] != '\t' && line[j] != '\r') ++j;
      out.push_back(line.substr(i, j - i));
      i = j;
    }
    return;
  }
  const char c = sep == Separator::kComma ? ',' : '\t';
  std::size_t start = 0;
  if (sep == Separator::kTab || line.find('"') == std::string_view::npos) {  // no quotes: the plain loop
    while (true) {
      const std::size_t pos = line.find(c, start);
      out.push_back(trim_blanks(line.substr(start, pos == std::string_view::npos ? std::string_view::npos : pos - start)));
      if (pos == std::string_view::npos) return;
      start = pos + 1;
    }
  }
  while (true) {
    std::size_t pos = start;
    const std::size_t first = line.find_first_not_of(" \t", start);
    if (sep == Separator::kComma && first != std::string_view::npos && line[first] == '"') {
      std::size_t close = first + 1;
      while (close < line.size()) {
        if (line[close] == '"' && close + 1 < line.size() && line[close + 1] == '"') {
          close += 2;
        } else if (line[close] == '"') {
          break;
        } else {
          ++close;
        }
      }
      out.push_back(line.substr(first + 1, std::min(close, line.size()) - first - 1));
      pos = line.find(c, std::min(close, line.size()));
    } else {
      pos = line.find(c, start);
      out.push_back(trim_blanks(line.substr(start, pos == std::string_view::npos ? std::string_view::npos : pos - start)));
    }
    if (pos == std::string_view::npos) break;
    start = pos + 1;
  }
}

std::optional<double> parse_number(std::string_view field) {
  field = trim_blanks(field);
  const char* first = field.data();
  const char* last = field.data() + field.size();
  if (first != last && *first == '+') ++first;
  double value = 0;
  const auto [ptr, ec] = std::from_chars(first, last, value);
  if (ec != std::errc() || ptr != last || first == last) return std::nullopt;
  return value;
}

}  // namespace hilstand
