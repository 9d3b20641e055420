#pragma once
// The options of every command that reads recorded data (estimate, prognose,
// simulate --profile), and the read itself: src/data/recording.h, with what
// it found said on standard error.

#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <string>

#include "data/recording.h"

namespace hilstand::cli {

struct DataArgs {
  std::string columns;
  bool discharge_negative = false;
  bool discharge_positive = false;
  bool unchecked = false;  // --unchecked-data: not checked against the battery (data_check.h)
  bool quiet = false;
};

inline void add_data_options(CLI::App* cmd, DataArgs& a) {
  cmd->add_option("--columns", a.columns,
                  "Columns the file names otherwise: role=column[:unit],... with roles time, current, voltage, power, "
                  "motor_current, pack1..pack8 (e.g. \"time=Elapsed,current=I_meas:mA\"); the rest are found by name");
  cmd->add_flag("--discharge-negative", a.discharge_negative,
                "The file counts discharge current negative (overrides its format's convention)");
  cmd->add_flag("--discharge-positive", a.discharge_positive,
                "The file counts discharge current positive (overrides its format's convention)")
      ->excludes("--discharge-negative");
  cmd->add_flag("--unchecked-data", a.unchecked,
                "Use the data even where they do not fit the battery (voltage range, 20 C, charge balance, sign)");
  cmd->add_flag("--quiet-data", a.quiet, "Do not say which columns and units were read");
}

inline data::ReadOptions read_options(const DataArgs& a) {
  data::ReadOptions o;
  if (!a.columns.empty()) o.columns = data::parse_column_choices(a.columns);
  if (a.discharge_negative) o.discharge = data::DischargeSign::kNegative;
  if (a.discharge_positive) o.discharge = data::DischargeSign::kPositive;
  return o;
}

inline data::Recording read_data(const std::string& path, const DataArgs& a) {
  data::Recording r = data::read_recording(path, read_options(a));
  if (!a.quiet) {
    fmt::print(stderr, "{}: {} rows, {}\n", path, r.size(), r.format);
    for (const auto& n : r.notes) fmt::print(stderr, "  {}\n", n);
  }
  return r;
}

}  // namespace hilstand::cli
