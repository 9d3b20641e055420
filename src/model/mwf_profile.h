#pragma once
// A Maccor waveform (model/mwf.h) as a profile: what `[profile] current =
// "drive.mwf"` replays. In waveform mode the file's rows go to the cycler as
// they are (LoadProfile::waveform); in direct mode the runner sends a current
// set point every tick, so each row becomes currents: a current row its own
// value, a power row (or a row whose power or resistance limit binds) the
// current it would sink from the modelled string, i = P / V_string at the
// start of each tick, the string stepped along the profile (the conversion
// derive_current_profile makes for a flight plan's power; src/model/README.md,
// "Maccor waveforms").

#include <cstddef>
#include <string>
#include <string_view>
#include <vector>

#include "model/battery_model.h"
#include "model/load_profile.h"
#include "model/mwf.h"

namespace hilstand {

// What a waveform holds, read from its rows alone (no model).
struct WaveformSummary {
  std::size_t rows = 0;
  std::size_t charge_rows = 0, discharge_rows = 0, rest_rows = 0;
  std::size_t current_rows = 0, power_rows = 0;
  std::size_t limited_rows = 0;   // rows with a current, power or resistance limit
  std::size_t end_rows = 0;       // rows with a voltage end condition
  std::size_t off_tick_rows = 0;  // rows that do not end on the replay tick (direct mode holds a row per tick)
  double duration_s = 0;
  // Discharge positive; 0 when no row of that control.
  double min_current_a = 0, max_current_a = 0;
  double min_power_w = 0, max_power_w = 0;
};
WaveformSummary summarize_waveform(const std::vector<mwf::WaveformRow>& rows, double tick_s = 0.1);

struct WaveformProfile {
  LoadProfile profile;  // kCurrent, a sample every tick_s; the rows in profile.waveform
  WaveformSummary summary;
  std::size_t converted_ticks = 0;  // ticks whose current came from the modelled string
  double min_current_a = 0, max_current_a = 0;  // of the converted profile, discharge positive
  // One sentence on how rows became currents (always set: it also says what
  // direct mode leaves to the experiment's limits).
  std::string conversion;
};

// The rows as currents along a string of `packs` starting at soc0.
WaveformProfile waveform_profile(const std::string& path, std::vector<mwf::WaveformRow> rows,
                                 const std::vector<BatteryParams>& packs, double soc0, double tick_s = 0.1);

// Parses `text` (the file at `path`) and converts it; an InputError listing
// every refused line and field (up to 10) otherwise.
WaveformProfile load_waveform_profile(const std::string& path, std::string_view text,
                                      const std::vector<BatteryParams>& packs, double soc0, double tick_s = 0.1);

}  // namespace hilstand
