#pragma once
// Experiment and campaign files (experiments/*.toml; reference in README.md
// beside this file). Reading one checks everything that can be checked before
// a stand is touched, and reports every problem at once with file, line,
// column and what was expected. The result is plain value structs, SI units,
// paths resolved against the file that names them.

#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "common/input_file.h"
#include "common/procedure.h"
#include "common/safety_limits.h"
#include "common/toml_reader.h"
#include "maccor/procedure_file.h"
#include "model/battery_file.h"
#include "model/battery_model.h"
#include "model/load_profile.h"
#include "records/run_record.h"

namespace hilstand::experiments {

struct StandSpec {
  enum class Kind { kSimulatedRig, kHardware };
  Kind kind = Kind::kSimulatedRig;
  std::string rig_path;    // kSimulatedRig: the rig file; hilstand starts hilstand-sim on it
  int channel = 1;         // the rig's or the cycler's channel, 1-based
  std::string cycler_uri;  // kHardware: e.g. "tcp://192.168.1.20:57570" (or a running hilstand-sim)
  std::string relay_uri;   // kHardware: e.g. "serial:///dev/ttyUSB0?baud=9600"
  struct Relay {
    int relay = 1;  // the board's channel, 1-based
    double resistance_ohm = 0;
  };
  std::vector<Relay> relay_bank;  // kHardware: [[stand.relay]]; a rig file brings its own
  // A waveform replay's files ([profile] mode = "waveform"), kHardware: the
  // tester's Maccor folder where it is mounted (empty: written for the operator).
  std::string waveform_dir;
  // The most rows the cycler takes in a waveform (waveform_max_rows).
  std::size_t waveform_max_rows = 65535;
  // Which device is the parasitic load: the relay bank (the default) or a
  // programmable electronic load in constant-resistance mode (load = "eload").
  enum class Load { kRelayBank, kElectronicLoad };
  Load load = Load::kRelayBank;
  // kHardware with kElectronicLoad: its URI, range and host-loss watchdog (0:
  // it has none); a simulated rig's load comes from the rig file's [channel.eload].
  std::string eload_uri;  // e.g. "tcp://192.168.1.30:5025"
  double eload_min_resistance_ohm = 0;
  double eload_max_resistance_ohm = 0;
  double eload_watchdog_s = 0;
};

// How the cycler replays a profile: a set point a tick over MacNet (direct
// mode), or the whole profile as a waveform it plays on its own clock.
enum class ReplayMode { kDirect, kWaveform };

struct PackSpec {
  std::string battery_path;  // the parameter file
  PackOverrides overrides;   // as written in the experiment
  BatteryParams params;      // the file's parameters with the overrides applied
};

struct BatterySpec {
  double initial_soc = 1.0;
  std::vector<PackSpec> packs;  // in series, B1 first; 1 or 2
};

// A resistance across the string from at_s until until_s (or the end of the run).
// A [[parasitic]] entry naming a resistance profile is expanded into one event per row.
struct ParasiticEvent {
  double at_s = 0;
  double resistance_ohm = 0;
  std::optional<double> until_s;
};

// The [safety] table: hilstand::SafetyLimits (common/safety_limits.h); every field is required.

// What the experiment asks of the prognoser ([prognoser]) is the run record's
// (records/run_record.h): the prognoser's own PrognoserSettings
// (src/prognosis/prognoser.h) is built from it and the battery files.
using PrognoserSpec = records::RunRecordPrognoser;

struct Metadata {
  std::string operator_name;
  std::vector<std::string> pack_serials;
  std::string notes;
  std::map<std::string, std::string> extra;  // any other string key, kept as written
};

struct Experiment {
  std::string path;  // the file, as given
  std::string text;  // its contents, recorded with each run
  std::string name;
  std::string description;
  std::uint64_t seed = 0;
  StandSpec stand;
  BatterySpec battery;
  // What the cycler does: a replayed current profile ([profile]), or a
  // procedure of steps with stop conditions ([procedure]); exactly one.
  std::string profile_path;
  LoadProfile profile;  // loaded and checked against the safety limits; empty for a procedure
  ReplayMode replay_mode = ReplayMode::kDirect;  // [profile] mode
  std::optional<Procedure> procedure;
  // [profile] procedure: a Maccor procedure the cycler runs on its own (the
  // lab's .000 file, read and checked), instead of a profile replayed; its
  // length on the packs' battery model, from a dry run at read time.
  std::string cycler_procedure_path;
  std::shared_ptr<const maccor::ProcedureFile> cycler_procedure;
  double cycler_procedure_expected_s = 0;
  // What the prognoser predicts against: a flight plan ([flight_plan] file),
  // or a recorded current or power profile ([flight_plan] recorded: a real
  // flight log, demand/recorded_demand.h); a procedure may have neither (its
  // runs are estimated, not predicted).
  std::string flight_plan_path;
  std::string recorded_demand_path;
  LoadProfile recorded_demand;  // loaded and checked; empty unless recorded_demand_path
  std::vector<ParasiticEvent> parasitic;  // sorted by at_s, not overlapping
  SafetyLimits safety;
  PrognoserSpec prognoser;
  Metadata metadata;
  std::string variation;  // set for a run a campaign derived from its base, e.g. "parasitic_resistance = 10 ohm"
  // Every file read to validate it besides its own text (the profile, flight
  // plan, aircraft, recorded demand, battery and cell files, resistance
  // profiles, the rig), as read: what the run stores (RunHeader::inputs).
  std::vector<InputFile> inputs;
};

// The smallest pack's capacity, Ah: what a Maccor procedure's C-rates are taken in.
double procedure_capacity_ah(const Experiment& e);

// How long the run lasts at most: the profile's length, or the procedure's
// bound; for a Maccor procedure, its length in the dry run.
double planned_duration_s(const Experiment& e);

struct Campaign {
  std::string path;
  std::string text;
  std::string name;
  std::string description;
  bool single_experiment = false;  // the file was an experiment, run as a campaign of one
  std::vector<Experiment> experiments;  // in run order
  // parallel = true: the experiments run at once, each on its own channel
  // (hilstand's orchestrator), instead of one after another.
  bool parallel = false;
  // channels = [1, 2, 3, 4]: the channels to run the experiments on, instead
  // of each experiment's own [stand] channel. One after another, experiment k
  // runs on channels[k % n]; in parallel each starts on the first channel of
  // the list that is free, in order, as soon as one is. Each experiment's
  // stand.channel holds its first assignment.
  std::vector<int> channels;
  // rig = "...": every experiment on this simulated rig instead of its own
  // [stand] (the resolved path; empty: each its own).
  std::string rig_path;
};

template <typename T>
struct Loaded {
  std::optional<T> value;  // set only when there are no diagnostics
  std::vector<Diagnostic> diagnostics;
  // What was read, diagnostics or not (a campaign: every experiment it names,
  // each as far as it was read), so the stand it names is checked in the same
  // pass (drivers/stand/validate_stand.h). A field that did not read keeps its
  // default: empty, or 0.
  std::optional<T> partial;
  bool ok() const { return diagnostics.empty(); }
};

Loaded<Experiment> read_experiment(const std::string& path);
Loaded<Experiment> parse_experiment(const std::string& path, std::string_view text);
// An experiment or a campaign file (told apart by its [experiment] or [campaign] table).
Loaded<Campaign> read_plan(const std::string& path);
// As read_plan, throwing InputError listing every diagnostic.
Campaign load_plan(const std::string& path);

// Runs `c` on `channels` instead of its own (hilstand run --channels): as a
// campaign's 'channels' list, which it replaces. A single experiment becomes
// one run per channel, run in parallel (variation "channel N"). Throws
// InputError for an empty list or a channel listed twice.
void schedule_on_channels(Campaign& c, const std::vector<int>& channels);

// "1-4", "1,3,5-8": channel numbers (1-based), in the order given. Throws
// InputError naming `what` for anything else.
std::vector<int> parse_channel_list(std::string_view text, std::string_view what);

// The resolved experiment as the store records it with each run
// (runs.settings_json, written with records::to_json).
records::RunRecord run_record(const Experiment& e);

// Where the replayed profile and the flight plan the prognoser predicts with
// differ in length or energy (the string's, from the battery model along the
// profile) by more than the prognoser's load bounds: one sentence each, empty
// when they agree (replay_check.cc). `validate` and `run` print them.
std::vector<std::string> replay_warnings(const Experiment& e);

}  // namespace hilstand::experiments
