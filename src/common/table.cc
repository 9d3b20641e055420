#include "common/table.h"

#include <fmt/format.h>

#include <charconv>
#include <fstream>
#include <sstream>

#include "common/error.h"

namespace hilstand {
namespace {

enum class Separator { kComma, kTab, kSpaces };

Separator detect_separator(std::string_view header) {
  if (header.find(',') != std::string_view::npos) return Separator::kComma;
  if (header.find('\t') != std::string_view::npos) return Separator::kTab;
  return Separator::kSpaces;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r')) s.remove_suffix(1);
  return s;
}

std::vector<std::string_view> split(std::string_view line, Separator sep) {
  std::vector<std::string_view> fields;
  if (sep == Separator::kSpaces) {
    std::size_t i = 0;
    while (i < line.size()) {
      while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
      if (i >= line.size()) break;
      std::size_t j = i;
      while (j < line.size() && line[j] != ' ' && line[j] != '\t' && line[j] != '\r') ++j;
      fields.push_back(line.substr(i, j - i));
      i = j;
    }
    return fields;
  }
  const char c = sep == Separator::kComma ? ',' : '\t';
  std::size_t start = 0;
  for (;;) {
    const std::size_t pos = line.find(c, start);
    fields.push_back(trim(line.substr(start, pos == std::string_view::npos ? std::string_view::npos : pos - start)));
    if (pos == std::string_view::npos) break;
    start = pos + 1;
  }
  return fields;
}

std::optional<double> parse_double(std::string_view field) {
  double value = 0;
  const char* first = field.data();
  const char* last = field.data() + field.size();
  if (first != last && *first == '+') ++first;
  const auto [ptr, ec] = std::from_chars(first, last, value);
  if (ec != std::errc() || ptr != last || first == last) return std::nullopt;
  return value;
}

}  // namespace

std::optional<std::size_t> NumericTable::find_column(std::string_view name) const {
  for (std::size_t i = 0; i < columns.size(); ++i) {
    if (columns[i] == name) return i;
  }
  return std::nullopt;
}

std::size_t NumericTable::require_column(std::string_view name) const {
  if (auto i = find_column(name)) return *i;
  throw InputError(path, 1, fmt::format("no column '{}' in the header (it has: {})", name,
                                        excerpt(fmt::format("{}", fmt::join(columns, ", ")), 200)));
}

std::vector<double> NumericTable::column(std::string_view name) const {
  const std::size_t index = require_column(name);
  std::vector<double> values;
  values.reserve(rows.size());
  for (const auto& row : rows) values.push_back(row[index]);
  return values;
}

NumericTable parse_numeric_table(std::string_view text, const std::string& path) {
  NumericTable table;
  table.path = path;
  std::vector<std::string> problems;
  Separator sep = Separator::kComma;
  bool have_header = false;
  std::int64_t line_number = 0;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    const std::size_t end = text.find('\n', pos);
    std::string_view line = text.substr(pos, end == std::string_view::npos ? std::string_view::npos : end - pos);
    pos = end == std::string_view::npos ? text.size() + 1 : end + 1;
    ++line_number;
    const std::string_view content = trim(line);
    if (content.empty() || content.front() == '#') continue;
    if (!have_header) {
      sep = detect_separator(content);
      for (auto name : split(content, sep)) table.columns.emplace_back(name);
      for (std::size_t i = 0; i < table.columns.size(); ++i) {
        if (table.columns[i].empty()) throw InputError(path, line_number, fmt::format("header column {} has no name", i + 1));
      }
      have_header = true;
      continue;
    }
    const auto fields = split(content, sep);
    if (fields.size() != table.columns.size()) {
      problems.push_back(fmt::format("{}:{}: expected {} fields ({}), found {}", path, line_number,
                                     table.columns.size(), excerpt(fmt::format("{}", fmt::join(table.columns, ","))),
                                     fields.size()));
      continue;
    }
    std::vector<double> row(fields.size());
    bool ok = true;
    for (std::size_t i = 0; i < fields.size(); ++i) {
      const auto value = parse_double(fields[i]);
      if (!value) {
        problems.push_back(fmt::format("{}:{}: column '{}': '{}' is not a number", path, line_number,
                                       excerpt(table.columns[i]), excerpt(fields[i])));
        ok = false;
        break;
      }
      row[i] = *value;
    }
    if (ok) {
      table.rows.push_back(std::move(row));
      table.row_lines.push_back(line_number);
    }
  }
  if (!have_header) throw InputError(path, 0, "empty file: expected a header line with column names");
  if (!problems.empty()) {
    std::string message = fmt::format("{} bad row{}:", problems.size(), problems.size() == 1 ? "" : "s");
    for (std::size_t i = 0; i < problems.size() && i < 10; ++i) message += "\n  " + problems[i];
    if (problems.size() > 10) message += fmt::format("\n  ... and {} more", problems.size() - 10);
    throw InputError(message);
  }
  return table;
}

NumericTable read_numeric_table(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, 0, "cannot open file for reading");
  std::ostringstream buffer;
  buffer << in.rdbuf();
  return parse_numeric_table(buffer.str(), path);
}

CsvWriter::CsvWriter(std::ostream& out, const std::vector<std::string>& columns)
    : out_(out), width_(columns.size()) {
  out_ << fmt::format("{}\n", fmt::join(columns, ","));
}

void CsvWriter::row(const std::vector<double>& values) {
  std::string line;
  for (std::size_t i = 0; i < values.size() && i < width_; ++i) {
    if (i) line += ',';
    line += fmt::format("{:.10g}", values[i]);
  }
  line += '\n';
  out_ << line;
}

}  // namespace hilstand
