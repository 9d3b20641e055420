#pragma once
// The record of a run: the rows the runner produces and the results store
// keeps, as plain value structs with SI units in every name, and the text of
// each enum value as the store writes it. The bottom layer that the runner and
// the store share, so that the 10 Hz core builds without a database. Times are
// run time in seconds from the start of the run (the cycler's clock), except
// the wall-clock start and end of a run.

#include <array>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "common/input_file.h"
#include "common/packs.h"
#include "common/procedure.h"
#include "common/verdict.h"

namespace hilstand {

inline constexpr double kNoValue = std::numeric_limits<double>::quiet_NaN();  // stored as NULL

struct CampaignHeader {
  std::string name;
  std::string file_path;  // the campaign file, or empty for a single experiment
  std::string file_text;  // its text; its SHA-256 is computed by the store
  std::chrono::system_clock::time_point created_at;
  std::string notes;
  std::string uuid;  // empty: the store makes a random one (version 4)
};

struct RunHeader {
  std::string experiment_name;
  std::string experiment_path;
  std::string experiment_text;  // the file as run; the store records its SHA-256
  std::string hilstand_version;
  std::string stand_identity;   // e.g. "hilstand-sim edge540-stand.toml" or the cycler's identity reply
  std::chrono::system_clock::time_point started_at;
  std::optional<std::int64_t> campaign_id;
  std::optional<std::int64_t> campaign_position;  // 0-based order in the campaign
  std::string settings_json = "{}";  // the resolved experiment, for queries with json_extract
  std::optional<std::int64_t> seed;
  // Schema version 7. uuid: empty, the store makes a random one (version 4).
  std::string uuid;
  std::string stand_host;      // the host the run ran on (gethostname)
  std::string cycler_serial;   // the cycler's serial where known, else empty
  std::optional<std::int64_t> channel;  // the stand's channel, 1-based
  // Schema version 8: from the run's record, what queries filter runs on.
  std::optional<double> profile_end_s;          // the replayed profile's end; 0: none (a procedure)
  std::optional<double> prediction_interval_s;  // the live prognoser's
  // Every file the run read, as read (run_inputs; the bytes once in input_files).
  std::vector<InputFile> inputs;
};

constexpr std::array<double, kMaxPacksPerString> no_pack_voltages() {
  std::array<double, kMaxPacksPerString> v{};
  v.fill(kNoValue);
  return v;
}

// One 10 Hz reading. A quantity not measured is kNoValue (stored as NULL).
struct SampleRow {
  double time_s = 0;
  double set_current_a = kNoValue;       // the set point sent to the cycler
  double cycler_current_a = kNoValue;    // what the cycler measured
  double battery_current_a = kNoValue;   // through the packs (cycler plus parasitic)
  double string_voltage_v = kNoValue;
  // Pack k's voltage (0-based, string order) in pack_voltage_v[k]; packs the
  // string does not have are kNoValue. A fixed array, so a sample stays a
  // plain value the store buffers without allocating.
  std::array<double, kMaxPacksPerString> pack_voltage_v = no_pack_voltages();
  bool relay_closed = false;
  double parasitic_resistance_ohm = kNoValue;  // connected resistance; kNoValue when none
};

// One pack's UKF estimate at one sample. pack is 1-based.
struct EstimateRow {
  double time_s = 0;
  int pack = 1;
  double soc = kNoValue;
  double soc_std = kNoValue;
  double voltage_est_v = kNoValue;
  double innovation_v = kNoValue;
  double nis = kNoValue;  // normalised innovation squared
};

// One prediction. verdict: to_string(Verdict) (common/verdict.h), "safe",
// "uncertain" or "unsafe" (the run_summary view keys on "unsafe"); the reader
// refuses any other text. eod_* is kNoValue when the end of discharge is beyond
// the prediction horizon.
struct PredictionRow {
  double time_s = 0;
  std::optional<int> pack;  // nullopt: the prediction for the whole string
  double soc_eom_min = kNoValue, soc_eom_median = kNoValue, soc_eom_max = kNoValue;
  double eod_time_min_s = kNoValue, eod_time_median_s = kNoValue, eod_time_max_s = kNoValue;
  Verdict verdict = Verdict::kUncertain;  // stored as its text (common/verdict.h)
  double probability_complete = kNoValue;
};

struct ParasiticRow {
  double time_s = 0;
  double i_p_a = kNoValue;
  double R_p_ohm = kNoValue;         // instantaneous
  double R_p_median_ohm = kNoValue;  // running median, the reported estimate
  int episode = 0;  // 1-based episode of the load within the analysis (a load that comes and goes); 0: unknown, NULL
};

enum class EventKind {
  kStateChange,       // detail: "preparing -> running"
  kRelaySwitch,       // detail: "closed 10 ohm" / "open"
  kDetection,         // parasitic load detected
  kCutoff,            // a pack reached the low-voltage cut-off
  kThrottleRejection, // the cycler refused or throttled a set point
  kReconnect,
  kError,
  kInfo,
  kStep,  // a procedure step began: "step 2 'relax' (rest)"
  // The cycler and the procedure it runs disagree (maccor/shadow.h): "overran_end: step 3 ..."
  kDisagreement,
};
std::string_view to_string(EventKind k);  // "state_change", "relay_switch", ...
std::optional<EventKind> parse_event_kind(std::string_view s);  // nullopt for any other text
std::span<const EventKind> all_event_kinds();

struct EventRow {
  double time_s = 0;
  EventKind kind = EventKind::kInfo;
  std::string detail;
};

// One step of a procedure run, as it went: when it began and ended and why
// (the steps table, schema version 6). index is 1-based, in the order played.
struct StepRow {
  int index = 0;
  std::string name;
  ProcedureStep::Kind kind = ProcedureStep::Kind::kRest;
  double started_s = 0;
  double ended_s = 0;
  std::string end_reason;  // "pack voltage <= 17.2 V", "duration 1800 s", "run ended: ..."
  double charge_c = 0;     // passed during the step, discharge positive
};

// What an analysis of a run is: the live one the runner makes with the run, or
// a re-analysis of its samples (hilstand reprocess).
enum class AnalysisKind { kLive, kReprocess };
std::string_view to_string(AnalysisKind k);                      // "live", "reprocess"
std::optional<AnalysisKind> parse_analysis_kind(std::string_view s);  // nullopt for any other text
std::span<const AnalysisKind> all_analysis_kinds();

// A re-analysis of a run's samples (hilstand reprocess): its identity and
// what it produced. The live analysis of each run is created with the run.
struct AnalysisHeader {
  std::int64_t run_id = 0;
  std::string name;                  // unique within the run; "live" is the runner's
  std::string settings_json = "{}";  // the settings it ran with, resolved
  std::string hilstand_version;
  std::chrono::system_clock::time_point created_at;
  std::string notes;
};

struct AnalysisRows {
  std::vector<EstimateRow> estimates;
  std::vector<PredictionRow> predictions;
  std::vector<ParasiticRow> parasitic;
  std::vector<EventRow> events;  // what the analysis concluded, e.g. a detection
};

// How a run ended. kRunning is the value of a run still open; kInterrupted is
// set by the store for a run whose writer died; kUnsafeStop ("unsafe_stop",
// schema version 4) is a stop that could not make the stand safe.
enum class RunOutcome { kRunning, kCompleted, kAborted, kFailed, kInterrupted, kUnsafeStop };
std::string_view to_string(RunOutcome o);
std::optional<RunOutcome> parse_outcome(std::string_view s);  // nullopt for any other text
std::span<const RunOutcome> all_outcomes();

// Why a run ended, as a kind that a test, a query or a program matches; the
// run's reason says the rest in words (schema version 8: runs.end_kind).
enum class EndKind {
  kNone,               // "": still running, or ended before schema version 8
  kPlannedEnd,         // "planned_end": the profile, waveform or procedure ran to its end
  kCutoff,             // "cutoff": a pack reached the cut-off (the run's check or the cycler's voltage limit)
  kOperatorStop,       // "operator_stop": hilstand stop, the terminal's Ctrl-C, a signal
  kImplausibleReading, // "implausible_reading": a reading not believed (not a number, out of range)
  kCrossCheck,         // "cross_check": a reading that disagrees with what was commanded
  kCyclerEnded,        // "cycler_ended": the cycler ended the test or waveform itself, early
  kCyclerRefused,      // "cycler_refused": the cycler did not take a set point
  kLateTick,           // "late_tick": a tick started too late for the cycler's watchdog
  kClockFault,         // "clock_fault": the cycler's test time went wrong
  kDeviceError,        // "device_error": a link or device failed and could not be resumed
  kStoreError,         // "store_error": the rows could not be recorded
  kStandUnavailable,   // "stand_unavailable": the stand did not open, so the run never started
  kInterrupted,        // "interrupted": the writing process died; marked by the next to open the file
  kError,              // "error": anything else (the reason says what)
};
std::string_view to_string(EndKind k);
std::optional<EndKind> parse_end_kind(std::string_view s);  // nullopt for any other text
std::span<const EndKind> all_end_kinds();

}  // namespace hilstand
