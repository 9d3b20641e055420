#pragma once
// Plain numeric tables: the CSV files hilstand reads (profiles, recorded runs)
// and writes (simulations, estimates, predictions).

#include <cstdint>
#include <optional>
#include <ostream>
#include <string>
#include <string_view>
#include <vector>

namespace hilstand {

struct NumericTable {
  std::string path;                        // where it was read from, for messages
  std::vector<std::string> columns;        // header names, in file order
  std::vector<std::vector<double>> rows;   // one entry per column in each row
  std::vector<std::int64_t> row_lines;     // file line number of each row

  std::optional<std::size_t> find_column(std::string_view name) const;
  // The column's index; throws InputError naming the file and the columns it has.
  std::size_t require_column(std::string_view name) const;
  std::vector<double> column(std::string_view name) const;
};

// Reads a header line and rows of numbers. Fields are separated by commas, tabs
// or runs of spaces (the separator is taken from the header line); blank lines
// and lines starting with '#' are skipped. Every bad row (a field that is not a
// number, the wrong number of fields) is reported with its line number, up to
// ten in one InputError.
NumericTable read_numeric_table(const std::string& path);
NumericTable parse_numeric_table(std::string_view text, const std::string& path_for_messages);

// Writes CSV with a header; numbers with enough digits to round-trip a float.
class CsvWriter {
 public:
  CsvWriter(std::ostream& out, const std::vector<std::string>& columns);
  void row(const std::vector<double>& values);

 private:
  std::ostream& out_;
  std::size_t width_;
};

}  // namespace hilstand
