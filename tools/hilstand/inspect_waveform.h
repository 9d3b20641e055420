#pragma once
// hilstand inspect on a Maccor waveform (.MWF): its rows, duration, current
// and power range, limits and ends, and every line and field it refuses.

#include <string>

namespace hilstand::cli {

// Prints what the waveform holds; kExitBadInput when any row is refused.
int inspect_waveform(const std::string& path);

}  // namespace hilstand::cli
