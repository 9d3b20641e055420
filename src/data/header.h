#pragma once
// The header of a recorded-data file: each column's name and unit, the format
// the set of names gives away, and which column fills which quantity.
// recording.cc reads the rows; README.md lists the names and conventions.

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "data/recording.h"

namespace hilstand::data {

// The role as --columns names it: "time", "current", ..., "pack3".
std::string role_label(Role role, int pack);

enum class Dimension { kTime, kCurrent, kVoltage, kPower };
Dimension dimension_of(Role role);
// The factor from `unit` (case-insensitive: "mA", "second", "V") to A, V, W or s;
// nullopt when it is no unit of that dimension.
std::optional<double> unit_scale(std::string_view unit, Dimension d);
std::string units_of(Dimension d);  // the units known, for messages

// A header field taken apart: "Test_Time(s)" is base "testtime", unit "s";
// "current_ma" is "current", "ma"; "Test Time / s" is "testtime", "s";
// "Amps" is "amps" with no unit given. base keeps only letters and digits,
// lower-cased; unit is lower-cased.
struct HeaderName {
  std::string raw;
  std::string base;
  std::optional<std::string> unit;
};
HeaderName parse_header_name(std::string_view field);

enum class Format {
  kTable,
  kHilstand,
  kBatteryDataFormat,
  kBatteryArchive,
  kArbin,
  kMaccor,
  kNeware,
  kBioLogic,
  kPec,
  kNasaPlayback
};
std::string_view format_name(Format f);
Format detect_format(const std::vector<HeaderName>& names, bool had_preamble);

// When a line is the header of a format hilstand recognises but cannot read,
// the sentence saying what it lacks (a Neware export of the Record ID layout
// has no test time); nullopt otherwise.
std::optional<std::string> header_lacks(const std::vector<HeaderName>& names);

// Whether a line's fields are the header: the columns chosen by hand are all
// there, and a time column and a current, voltage or power column are found
// (by hand or by name).
bool looks_like_header(const std::vector<HeaderName>& names, const std::vector<ColumnChoice>& choices);

struct Assigned {
  Role role = Role::kTime;
  int pack = 0;
  std::size_t index = 0;
  double scale = 1;
  bool clock = false;  // the unit is a clock layout (hh:mm:ss): a bare number is refused
  std::string note;    // "current: column 'Current(A)', A"
};

struct Assignment {
  Assigned time;
  std::optional<Assigned> current, voltage, power, motor_current;
  std::vector<Assigned> packs;  // pack 1, 2, ... with no gap
  DischargeSign discharge = DischargeSign::kPositive;
  std::string discharge_why;               // the convention's source, for the note
  // The column naming each row's step as charge or discharge (Maccor's State
  // or MD letter, a Step Type word): when there, it gives the current's sign.
  std::optional<std::size_t> mode_column;
};

// What a mode column's field says of the current: 'C' charge, 'D' discharge,
// 0 neither (rest, other, or a word hilstand does not know). Letters C and D
// (Maccor), words with "dchg", "dischrg" or "discharge", then "chg" or "charge".
char step_direction(std::string_view field);

// Throws InputError naming the file and header line when a quantity's column
// is ambiguous, has no unit, or has a unit of another dimension, or when a
// column chosen by hand is not in the header.
Assignment assign_columns(const std::vector<HeaderName>& names, Format format, const std::vector<ColumnChoice>& choices,
                          const std::string& path, std::int64_t header_line);

}  // namespace hilstand::data
