#pragma once
// A Maccor test procedure (.000), as the tester's procedure editor writes it:
// XML, <MaccorTestProcedure> with a header and <ProcSteps> of <TestStep>s,
// each with its type, mode and value, limits, end entries (what ends the
// step and which step comes next) and report entries (when a data record is
// written). Fields are padded with blanks as the editor pads them
// ("  Rest  ", "Voltage "); the reader trims them.
//
// read_procedure reads a file completely or not at all: every problem is a
// Diagnostic naming the file, the line, the step and the field. A step type,
// mode or end type the reader does not know is refused by name, never
// guessed at. Checking what the procedure does (a goto to a missing step, a
// loop with no exit, a charge that cannot end) is procedure_check.h.

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/toml_reader.h"  // Diagnostic

namespace hilstand::maccor {

enum class StepType {
  kRest,
  kCharge,             // "Charge"
  kDischarge,          // "Dischrge"
  kChargeFunction,     // "Chg Func": the value is a formula of the step's time, etc.
  kDischargeFunction,  // "Dis Func"
  kFastWave,           // "FastWave": the value names a waveform file (MWF)
  kDo,                 // "Do 1" .. "Do 3": where a loop starts
  kLoop,               // "Loop 1" .. "Loop 3": its end, with a Loop Cnt end entry
  kAdvanceCycle,       // "AdvCycle": the cycle counter goes up by one
  kEnd,                // "End": the test ends
};
// As the file spells it, trimmed: "Rest", "Charge", "Dischrge", "Chg Func", ...
// (a Do or Loop without its level: "Do", "Loop").
std::string_view to_string(StepType t);

enum class StepMode { kNone, kCurrent, kVoltage, kPower, kResistance };
std::string_view to_string(StepMode m);  // "", "Current", "Voltage", "Power", "Resistance"

// A quantity as a procedure writes it: a number in the unit of what it sets
// or limits (A, V, W, ohm), or a multiple of the cell's capacity ("2.0C":
// 2 A for a 1 Ah cell).
struct Amount {
  double value = 0;
  bool c_rate = false;
};

enum class EndType {
  kStepTime,     // "StepTime": time in the step
  kTestTime,     // "TestTime"
  kVoltage,      // "Voltage"
  kCurrent,      // "Current"
  kPower,        // "Power"
  kResistance,   // "Resistance"
  kCapacity,     // "Ah" (also "Capacity"): charge in the step
  kEnergy,       // "Wh" (also "Energy"): energy in the step
  kDvDt,         // "dV/dt": voltage change per time
  kLoopCount,    // "Loop Cnt" (on a Loop step)
};
std::string_view to_string(EndType t);

enum class Operator { kEqual, kLessOrEqual, kGreaterOrEqual, kLess, kGreater };
std::string_view to_string(Operator o);  // "=", "<=", ">=", "<", ">"

// One <EndEntry>: when `type` `op` `value` holds, the step ends and the test
// goes to step `goto_step`.
struct EndEntry {
  EndType type = EndType::kStepTime;
  Operator op = Operator::kEqual;
  // Seconds for StepTime and TestTime (written hh:mm:ss[.fff], or a number of
  // seconds); a count for Loop Cnt; otherwise in the unit of the type (V, A,
  // W, ohm, Ah, Wh, V/s), or a C-rate for a current or capacity.
  Amount value;
  std::string value_text;  // as written, trimmed
  int goto_step = 0;       // 1-based, as written ("023")
  bool channel_safety = false;  // <ChanSafetyEnd>True: a limit that guards the channel
  std::string special;          // <SpecialType>, trimmed; empty in every file we know
  int line = 0;
};

enum class ReportType { kStepTime, kTestTime, kVoltage, kCurrent, kPower, kCapacity, kEnergy };
std::string_view to_string(ReportType t);

// One <ReportEntry>: a data record each time `type` has changed by `value`
// (seconds for the times) since the last.
struct ReportEntry {
  ReportType type = ReportType::kStepTime;
  Amount value;
  std::string value_text;
  int line = 0;
};

struct Step {
  int number = 0;  // 1-based: the number the gotos use
  int line = 0;    // of its <TestStep>
  StepType type = StepType::kRest;
  int level = 0;   // a Do or Loop's 1..3; 0 otherwise
  StepMode mode = StepMode::kNone;
  std::optional<Amount> value;  // what the mode sets: A, V, W or ohm; a C-rate for a current
  std::string formula;          // Chg Func / Dis Func: the value as written ("0|4*CRATE*(STIME/3600)")
  std::string waveform;         // FastWave: the waveform's name as written
  // <Limits>: what the cycler holds the step to. A Current step's voltage
  // limit is its constant-voltage phase (CC-CV); a Voltage step's current limit caps it.
  std::optional<Amount> voltage_limit, current_limit, power_limit;
  std::vector<EndEntry> ends;
  std::vector<ReportEntry> reports;
  std::string range;    // <Range>: the current range ("4", "A"), as written
  std::string options;  // <Option1..3> joined, e.g. "NNN"
  std::string note;     // <StepNote>
};

struct ProcedureFile {
  std::string path;
  std::string description;     // <ProcDesc><desc>
  std::string editor_version;  // <BuildTestVersion> as major.minor.release.build
  int format_version = 0;      // <FileFormatVersion><BTVersion>
  std::vector<Step> steps;
};

struct ReadProcedure {
  std::optional<ProcedureFile> procedure;  // set only when there are no problems
  std::vector<Diagnostic> problems;
  bool ok() const { return problems.empty(); }
};

// Whether `text` is a Maccor procedure (its root element is MaccorTestProcedure),
// for telling one from hilstand's own files by content.
bool looks_like_procedure(std::string_view text);

ReadProcedure read_procedure(const std::string& path);
ReadProcedure parse_procedure(const std::string& path, std::string_view text);

// "00:15:00", "1:02:03.5", "90" (seconds) to seconds; nullopt for anything else.
std::optional<double> parse_duration(std::string_view text);

}  // namespace hilstand::maccor
