#pragma once
// Load profiles: a time series of current (A, discharge positive) or power (W)
// sampled at a fixed rate (10 Hz for the paper's flights), held constant
// between samples (zero-order hold, as a cycler replays set points).

#include <cstdint>
#include <string>
#include <vector>

#include "common/table.h"
#include "model/mwf.h"

namespace hilstand {

struct LoadProfile {
  enum class Kind { kCurrent, kPower };

  std::string path;
  Kind kind = Kind::kCurrent;
  std::vector<double> time_s;
  std::vector<double> value;  // A for kCurrent, W for kPower
  // A profile read from a Maccor waveform (model/mwf_profile.h): the file's
  // rows, which a waveform replay hands to the cycler as they are; empty otherwise.
  std::vector<mwf::WaveformRow> waveform;
  std::string waveform_conversion;  // how those rows became the currents above (direct mode)

  double start_s() const { return time_s.front(); }
  double end_s() const { return time_s.back(); }
  double nominal_step_s() const;  // the median sample spacing
  // The sample in force at time t (the last one at or before t; the first before the start).
  double value_at(double t_s) const;
};

// Reads `time_s` and `current_a` or `power_w` from a CSV table and checks it:
// at least two rows, times never going back (a repeated one is an instant change, the later row holding), no
// gaps (a spacing over 1.5x the smallest non-zero one), every value finite. Each problem names the file and line.
LoadProfile load_profile(const std::string& path);
LoadProfile profile_from_table(const NumericTable& table);
// The same checks on series already read (lines: the file line of each sample, for messages).
LoadProfile profile_from_series(const std::string& path, LoadProfile::Kind kind, std::vector<double> time_s,
                                std::vector<double> value, const std::vector<std::int64_t>& lines);

}  // namespace hilstand
