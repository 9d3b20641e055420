#pragma once
// Battery Data Format CSV out (the Battery Data Alliance's format, machine
// column names): what `hilstand export --format bdf` writes, one file per pack,
// so other tools read hilstand's runs. recording.h reads it back.

#include <optional>
#include <ostream>

namespace hilstand::data {

class BdfWriter {
 public:
  // unix_start_s: the test's start as seconds since 1970 (the recommended
  // unix_time_second column); without it the column is left out.
  BdfWriter(std::ostream& out, std::optional<double> unix_start_s);
  // current_a in hilstand's sign (discharge positive); the file has the
  // format's, charge positive.
  void row(double test_time_s, double voltage_v, double current_a);
  std::size_t rows() const { return rows_; }

 private:
  std::ostream& out_;
  std::optional<double> unix_start_s_;
  std::size_t rows_ = 0;
};

}  // namespace hilstand::data
