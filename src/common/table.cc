#include "common/table.h"

#include <fmt/format.h>

#include <fstream>
#include <sstream>

#include "common/error.h"
#include "common/fields.h"

namespace hilstand {
namespace {

Separator detect_separator(std::string_view header) {
  if (header.find(',') != std::string_view::npos) return Separator::kComma;
  if (header.find('\t') != std::string_view::npos) return Separator::kTab;
  return Separator::kBlanks;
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
  std::vector<std::string_view> fields;
  bool have_header = false;
  std::int64_t line_number = 0;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    const std::size_t end = text.find('\n', pos);
    std::string_view line = text.substr(pos, end == std::string_view::npos ? std::string_view::npos : end - pos);
    pos = end == std::string_view::npos ? text.size() + 1 : end + 1;
    ++line_number;
    const std::string_view content = trim_blanks(line);
    if (content.empty() || content.front() == '#') continue;
    if (!have_header) {
      sep = detect_separator(content);
      split_fields(content, sep, fields);
      for (auto name : fields) table.columns.emplace_back(name);
      for (std::size_t i = 0; i < table.columns.size(); ++i) {
        if (table.columns[i].empty()) throw InputError(path, line_number, fmt::format("header column {} has no name", i + 1));
      }
      have_header = true;
      continue;
    }
    split_fields(content, sep, fields);
    if (fields.size() != table.columns.size()) {
      problems.push_back(fmt::format("{}:{}: expected {} fields ({}), found {}", path, line_number,
                                     table.columns.size(), excerpt(fmt::format("{}", fmt::join(table.columns, ","))),
                                     fields.size()));
      continue;
    }
    std::vector<double> row(fields.size());
    bool ok = true;
    for (std::size_t i = 0; i < fields.size(); ++i) {
      const auto value = parse_number(fields[i]);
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
