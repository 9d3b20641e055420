#pragma once
// RunRecord: what a run was asked to do, as the store keeps it in
// runs.settings_json. `hilstand run` makes it from the experiment
// (experiments::run_record); everything that reads a stored run (the live
// analysis, reprocess, fit, the report, the live page, both engines) reads it
// through read_run_record. This file and run_record.cc are the only code that
// knows the record's JSON keys.
//
// The record is versioned. Version 1 is the shape `hilstand run` has written
// since runs recorded their settings, now with a "record_version" key; a
// record without that key is read as version 1. Databases from before the
// settings were recorded hold '{}': it reads, with every key listed as absent.

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace hilstand::records {

struct RunRecordStand {
  std::string kind = "simulated_rig";  // or "hardware"
  std::string rig_path;
  int channel = 1;
  std::string cycler_uri;
  std::string relay_uri;
  std::string load = "relays";  // or "eload"
  // A hardware stand's electronic load; absent otherwise.
  std::optional<std::string> eload_uri;
  double eload_min_resistance_ohm = 0;
  double eload_max_resistance_ohm = 0;
  double eload_watchdog_s = 0;
};

struct RunRecordPack {
  std::string battery_path;
  double q_max_c = 0;
  double R_s_ohm = 0;
  bool q_max_override = false;  // the experiment overrode the file's value
  bool R_s_override = false;
};

struct RunRecordStep {
  std::string name;
  std::string kind;
  std::vector<std::string> until;  // each stop condition in words
};

struct RunRecordProcedure {
  std::vector<RunRecordStep> steps;
  double bound_s = 0;
};

struct RunRecordParasitic {
  double at_s = 0;
  double resistance_ohm = 0;
  std::optional<double> until_s;
};

struct RunRecordSafety {
  double pack_min_voltage_v = 17.0;
  double pack_max_voltage_v = 21.25;
  double max_discharge_current_a = 100.0;
  double max_charge_current_a = 0.0;
  double watchdog_s = 2.0;
  std::string on_controller_loss = "stop";  // or "play_on"
};

// The experiment's [prognoser] table, in seconds.
struct RunRecordPrognoser {
  double prediction_interval_s = 30.0;
  double load_bound_fraction = 0.3;   // +- on the plan's median power demand
  double detection_threshold_a = 0;   // 0: the detector's default
  // The completion probability's sampled demands per prediction (0: none);
  // unset: the prognoser's default. Written only when set.
  std::optional<std::size_t> completion_samples;
  // Consecutive samples over the threshold that make a detection; unset: the
  // detector's default. Written only when set (a re-analysis may set it).
  std::optional<int> detection_debounce_samples;
};
inline constexpr std::size_t kMaxCompletionSamples = 1'000'000;

// The range of a prediction interval either reader accepts ("" when `s` is in it).
std::string check_prediction_interval(double s);
inline constexpr double kMinPredictionIntervalS = 0.1;  // one sample
inline constexpr double kMaxPredictionIntervalS = 3600;

struct RunRecordMetadata {
  std::string operator_name;
  std::vector<std::string> pack_serials;
  std::string notes;
  std::map<std::string, std::string> extra;  // any other key, kept as written
};

struct RunRecord {
  static constexpr int kVersion = 1;
  int version = kVersion;
  std::string name;
  std::string description;
  std::string variation;
  std::uint64_t seed = 0;
  RunRecordStand stand;
  double initial_soc = 1.0;
  std::vector<RunRecordPack> packs;  // in string order
  std::string profile_path;
  double profile_end_s = 0;   // 0: no replayed profile (a procedure)
  // "direct" or "waveform"; "procedure" for a Maccor procedure the cycler
  // ran (profile_path is its .000 file); empty with no profile.
  std::string profile_mode;
  std::string flight_plan_path;      // empty: no flight plan
  std::string recorded_demand_path;  // a recorded demand instead of a plan; empty: none
  std::optional<RunRecordProcedure> procedure;
  std::vector<RunRecordParasitic> parasitic;
  RunRecordSafety safety;
  RunRecordPrognoser prognoser;
  RunRecordMetadata metadata;
  // A re-analysis's record (analyses.settings_json): the prognoser file whose
  // changes it holds. Empty for a run's own; written only when set.
  std::string prognoser_file;
  // Read from a stored record: the keys (as JSON pointers) the record did not
  // hold, whose fields keep their defaults. Empty for a record `hilstand run`
  // wrote.
  std::vector<std::string> absent;
};

std::string to_json(const RunRecord& r);

// Reads a stored record. `where` names the run in messages. A key that is
// absent keeps its default and is listed in `absent`; one of the wrong type,
// text that is not a JSON object, or a version newer than this build reads
// throws InputError naming the key.
RunRecord read_run_record(std::string_view json, const std::string& where);

// Throws InputError naming the first key an analysis of the run needs
// (prognoser, battery, cut-off, seed, demand) that the record did not hold.
void require_analysis_keys(const RunRecord& r, const std::string& where);

}  // namespace hilstand::records
