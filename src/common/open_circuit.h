#pragma once
// The resistance of an open circuit: what is across the battery string when no
// parasitic load is connected. One value for every layer (the model, the
// diagnosis, the runner, the relay and simulator drivers): infinity, so V / R
// is 0 A with no special case, and never a sentinel 0 that reads as a short.

#include <cmath>
#include <limits>

namespace hilstand {

inline constexpr double kOpenCircuitOhm = std::numeric_limits<double>::infinity();

inline bool is_open_circuit(double resistance_ohm) { return std::isinf(resistance_ohm) && resistance_ohm > 0; }

}  // namespace hilstand
