#include "data/bdf_writer.h"

#include <fmt/format.h>

namespace hilstand::data {

BdfWriter::BdfWriter(std::ostream& out, std::optional<double> unix_start_s) : out_(out), unix_start_s_(unix_start_s) {
  out_ << (unix_start_s_ ? "test_time_second,voltage_volt,current_ampere,unix_time_second\n"
                         : "test_time_second,voltage_volt,current_ampere\n");
}

void BdfWriter::row(double test_time_s, double voltage_v, double current_a) {
  // current_a + 0.0: a rest's zero is written 0, not -0.
  std::string line = fmt::format("{:.10g},{:.10g},{:.10g}", test_time_s, voltage_v, -current_a + 0.0);
  if (unix_start_s_) line += fmt::format(",{:.3f}", *unix_start_s_ + test_time_s);
  line += '\n';
  out_ << line;
  ++rows_;
}

}  // namespace hilstand::data
