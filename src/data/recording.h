#pragma once
// Recorded data from the lab: one reader for the files `hilstand estimate`,
// `prognose` and `simulate --profile` take (and `fit` will), whichever program
// wrote them. Columns are found by name and their units read from the header
// (`current_ma`, `Current(A)`, `Test_Time(s)`, `voltage_volt`, `Test Time / s`);
// README.md beside this file lists the names and the formats recognised.
//
// Nothing is guessed silently: a column that could mean two things, a unit
// that is not given, a bad row, is an InputError naming the file and the line;
// what the reader chose (column, unit, sign convention) is in Recording::notes.

#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace hilstand::data {

// What a column holds. kMotorCurrent is the current the cycler drew when the
// file also has the battery's (hilstand's own run files).
enum class Role { kTime, kCurrent, kVoltage, kPower, kMotorCurrent, kPackVoltage };

// `--columns` entries: role=column or role=column:unit, comma-separated, e.g.
// "time=Elapsed,current=I_meas:mA,pack2=V2:V". Roles: time, current, voltage,
// power, motor_current, pack1 .. pack8. Throws InputError naming `option`.
struct ColumnChoice {
  Role role = Role::kTime;
  int pack = 0;  // 1-based, for kPackVoltage
  std::string column;
  std::optional<std::string> unit;
};
std::vector<ColumnChoice> parse_column_choices(std::string_view spec, std::string_view option = "--columns");

// Which sign a discharge current has in the file. hilstand's own convention
// (and the default for a file of no known format) is positive.
enum class DischargeSign { kPositive, kNegative };

struct ReadOptions {
  std::vector<ColumnChoice> columns;          // chosen by hand; the rest found by name
  std::optional<DischargeSign> discharge;     // overrides the format's convention
};

// A column the reader took: its role, its name in the header and the factor
// from its unit to hilstand's (what a check names when it proposes another unit).
struct ColumnRead {
  Role role = Role::kTime;
  int pack = 0;  // 1-based, for kPackVoltage
  std::string column;
  double scale = 1;
};

struct Recording {
  std::string path;
  std::string format;  // e.g. "Arbin CSV export"; "table" when no known format
  std::vector<double> time_s;
  // Each quantity the file has, one value per row, in hilstand's units and
  // convention (A, V, W, s; discharge positive); empty when the file lacks it.
  std::vector<double> current_a;
  std::vector<double> voltage_v;
  std::vector<double> power_w;
  std::vector<double> motor_current_a;
  std::vector<std::vector<double>> pack_voltage_v;  // pack 1, 2, ... as far as the file numbers them
  std::vector<std::int64_t> lines;                  // file line of each row, for messages
  // Rows at the same time as the row before (a step change logged at the same
  // test time, or a coarse clock): kept in file order, an instantaneous change.
  std::size_t repeated_times = 0;
  std::vector<std::string> notes;                   // what was read from where, for the user
  std::vector<ColumnRead> columns;                  // each column used, in the order read
  DischargeSign discharge = DischargeSign::kPositive;  // the file's convention, as read (given or the format's)

  std::size_t size() const { return time_s.size(); }
};

// Reads a file: finds the header (after any preamble, as a Maccor export has),
// the separator (comma, tab or runs of blanks), the columns by name, and every
// row. Rows must have finite values in every column used and times that do
// not go back (a row may repeat the previous row's time: it is kept, and
// counted in repeated_times); any other column may hold anything.
// Throws InputError naming the file and line of each problem.
// The file is read a block at a time (a pipe too, e.g. <(zcat run.csv.gz)):
// the rows take memory, the text does not.
Recording read_recording(const std::string& path, const ReadOptions& options = {});
// The same read for files larger than memory: `on_block` gets the rows
// `block_rows` at a time, each block a Recording with every header field set
// and this block's rows only; the Recording returned has every field and note
// and no rows. Memory is a block of rows and a 1 MiB buffer, whatever the
// file's size. A bad row still throws, at the end, after the good rows were
// handed on.
Recording stream_recording(const std::string& path, const ReadOptions& options, std::size_t block_rows,
                           const std::function<void(const Recording& block)>& on_block);
Recording parse_recording(std::string_view text, const std::string& path_for_messages, const ReadOptions& options = {});

// The current of each row: the file's, or power / voltage where it gave power
// and voltage only (noted). Throws InputError when it has neither.
std::vector<double> current_or_from_power(Recording& r);

}  // namespace hilstand::data
