#pragma once
// The files a run read (the experiment, its profile, flight plan, aircraft,
// battery and rig files, the campaign), by role and by the path as the run
// used it, with their bytes: stored with the run (schema version 7,
// run_inputs and input_files) so a run can be reported and re-analysed from
// its database alone, anywhere.

#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace hilstand {

enum class InputRole {
  kExperiment,
  kProfile,         // the replayed current profile
  kFlightPlan,      // what the prognoser predicts against
  kAircraft,        // the flight plan's aircraft file
  kRecordedDemand,  // a recorded current or power profile predicted against ([flight_plan] recorded)
  kBattery,         // a pack's parameter file
  kRig,             // the simulated rig file
  kCampaign,
  kResistanceProfile,  // a [[parasitic]] resistance profile
};
std::string_view to_string(InputRole r);  // "experiment", "profile", "flight_plan", ...
std::optional<InputRole> parse_input_role(std::string_view s);  // nullopt for any other text
std::span<const InputRole> all_input_roles();

struct InputFile {
  InputRole role = InputRole::kExperiment;
  std::string path;     // as the run used it
  std::string content;  // the bytes read
};

// The file's bytes. Throws InputError naming the file when it cannot be read.
std::string read_file_bytes(const std::string& path);

// Adds `f` unless the same role and path is already there (a file two packs share is stored once).
void add_input(std::vector<InputFile>& inputs, InputFile f);

// The input of that role and path, or nullptr.
const InputFile* find_input(const std::vector<InputFile>& inputs, InputRole role, std::string_view path);

}  // namespace hilstand
