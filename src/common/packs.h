#pragma once
// How many packs in series one battery string may have: the experiment reader
// refuses more, the store records this many pack voltages per sample
// (samples.pack1_voltage_v .. pack8_voltage_v, src/store/SCHEMA.md).

#include <cstddef>

namespace hilstand {

inline constexpr std::size_t kMaxPacksPerString = 8;

}  // namespace hilstand
