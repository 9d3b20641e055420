#pragma once
// Maccor waveform files (.MWF): the one reader and writer. A waveform is what
// a cycler's FastWave step plays on its own clock, a row a segment held for
// its duration. The stand driver writes them for [profile] mode = "waveform",
// hilstand-sim plays what it parses here, a profile may be one, and `hilstand
// inspect` shows one: so writer, player and reader cannot disagree.
//
// The text: one row per line, 12 tab-separated fields, no header, CRLF (LF
// read too); `_` (or nothing) for an empty field:
//   state (C|D|R)  control (I|P)  value  limit_mode  limit_value  duration_s
//   end_mode  end_operation  end_value  report_mode  report_value  range
// What hilstand cannot honour is refused by line and field (src/model/README.md,
// "Maccor waveforms").

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

namespace hilstand::mwf {

inline constexpr char kEmpty = 0;  // an empty field ("_")

// One row of a waveform: a segment the cycler holds for duration_s.
struct WaveformRow {
  char state = 'R';       // 'C' charge, 'D' discharge, 'R' rest
  char control = 'I';     // 'I' current (value in A), 'P' power (value in W)
  double value = 0;       // >= 0: the state gives the direction
  // A clamp within the row: 'I' at most limit_value A, 'P' at most
  // limit_value W, 'R' a resistance of at least limit_value ohm (at most
  // V / limit_value A), 'V' a voltage the row may not pass (taken only where
  // the row's end condition comes first: hilstand plays no constant-voltage
  // hold); kEmpty none.
  char limit_mode = 'V';
  double limit_value = 0;
  double duration_s = 0.1;
  char end_mode = 'V';  // the voltage condition that ends the waveform step early; kEmpty none
  std::string end_operation = "<=";  // "<=" or ">="; empty with end_mode kEmpty
  double end_value = 0;
  char report_mode = 'T';  // a data record every report_value seconds; kEmpty none
  double report_value = 0.1;
  char range = 'A';  // 'A' auto or '1'..'4'; kEmpty none

  bool operator==(const WaveformRow&) const = default;

  // The signed set point, discharge positive, in the row's own unit (A or W).
  double signed_value() const { return state == 'D' ? value : state == 'C' ? -value : 0.0; }
  // The current the row sinks at string voltage voltage_v (discharge
  // positive): the value of a current row, P / V of a power row, then within
  // the row's current, power or resistance limit. One function for the
  // simulated cycler and the direct-mode conversion.
  double current_a(double voltage_v) const;
};

struct ParsedWaveform {
  std::vector<WaveformRow> rows;
  std::vector<std::string> errors;  // "line N, field F (name): ..."
  bool ok() const { return errors.empty(); }
};
ParsedWaveform parse_waveform(std::string_view text);

// The .MWF text, CRLF; numbers in the shortest fixed notation that reads back
// to the same double, so parse_waveform(format_waveform(rows)).rows == rows.
std::string format_waveform(const std::vector<WaveformRow>& rows);

double waveform_duration_s(const std::vector<WaveformRow>& rows);

// What a row carries besides its current when hilstand writes one: the
// cycler's own limits on the string, so a waveform left playing without the
// controller still stops at the cut-off.
struct WaveformEnds {
  double discharge_end_v = 0;    // a discharge row ends the step at or below this string voltage
  double charge_end_v = 0;       // a charge row ends it at or above this one
  double discharge_limit_v = 0;  // the clamp: never reached before the end condition
  double charge_limit_v = 0;
  double report_s = 0.1;
};

// Samples of the current (discharge positive), one every tick_s, turned into
// current rows: consecutive equal samples merged into one row (run-length),
// so a constant stretch costs one row however long it is. Values are rounded
// to 0.1 mA and durations to 0.1 ms, the digits the file carries.
std::vector<WaveformRow> waveform_rows(const std::vector<double>& current_a, double tick_s, const WaveformEnds& ends);

// What the cycler would refuse, checked before anything is sent.
struct WaveformLimits {
  // Not found in Maccor's published documentation; our assumption, to be
  // checked against the tester's manual (a stand file may change it).
  std::size_t max_rows = 65535;
  std::size_t max_name_chars = 24;  // the procedure's StepValue, and a file name without extension
  double max_current_a = 100;       // the channel's range
  double max_power_w = 5000;
  double min_duration_s = 0.01;  // the cycler's 10 ms tick
};

// One sentence per problem; empty when the cycler would take it.
std::vector<std::string> check_waveform(const std::vector<WaveformRow>& rows, std::string_view name,
                                        const WaveformLimits& limits);

// A name for a waveform from its content: a changed profile never plays a
// stale file of the same name. "HS" and 16 hex digits.
std::string waveform_name(std::string_view mwf_text);

// True for a path naming a Maccor waveform (.mwf, any case).
bool is_waveform_path(std::string_view path);

}  // namespace hilstand::mwf
