#pragma once
// The test procedure (.000, Maccor's XML) that plays a Maccor waveform with a
// FastWave step (PROTOCOL.md, "Waveform playback"). The waveform file itself
// is read and written in one place, the core's model/mwf.h; its names are
// here too for the driver code. Pure functions: text in, text out.

#include <string>
#include <string_view>

#include "model/mwf.h"

namespace hilstand::macnet {

using mwf::check_waveform;
using mwf::format_waveform;
using mwf::parse_waveform;
using mwf::ParsedWaveform;
using mwf::waveform_duration_s;
using mwf::waveform_name;
using mwf::waveform_rows;
using mwf::WaveformEnds;
using mwf::WaveformLimits;
using mwf::WaveformRow;

// A test procedure (.000, Maccor's XML) of one FastWave step playing
// `waveform_name`, then End.
std::string format_procedure(std::string_view waveform_name);
// The waveform a procedure's FastWave step plays; empty when there is none.
// Reads only what format_procedure writes (the simulated cycler's needs).
std::string procedure_waveform(std::string_view procedure_text);


}  // namespace hilstand::macnet
