#pragma once
// A string of packs in series (the paper's B1,2: two packs), with an optional
// parasitic resistance across the whole string (paper Section 5, Fig. 9). The
// one true-physics simulation used by the simulated rig and by test harnesses.

#include <cstddef>
#include <limits>
#include <vector>

#include "common/open_circuit.h"
#include "model/battery_model.h"

namespace hilstand {

class BatteryString {
 public:
  static constexpr double kOpen = kOpenCircuitOhm;

  // One model per pack (packs differ in q_max and R_s); all start at soc0.
  explicit BatteryString(std::vector<BatteryParams> packs, double soc0 = 1.0);

  std::size_t size() const { return models_.size(); }
  const BatteryModel& model(std::size_t pack) const { return models_[pack]; }
  const BatteryState& state(std::size_t pack) const { return states_[pack]; }
  void set_state(std::size_t pack, const BatteryState& x) { states_[pack] = x; }

  double pack_voltage_v(std::size_t pack) const { return models_[pack].voltage_v(states_[pack]); }
  double pack_soc(std::size_t pack) const { return models_[pack].soc(states_[pack]); }
  double voltage_v() const;  // sum of the pack voltages
  double min_pack_voltage_v() const;

  // Current through the parasitic resistance at the present string voltage
  // (Eq. 14 read forwards: i_p = V / R_p); 0 when open.
  double parasitic_current_a(double R_p_ohm) const { return R_p_ohm == kOpen ? 0.0 : voltage_v() / R_p_ohm; }

  // Advances every pack by dt_s. The load (cycler or motors) draws
  // load_current_a, the parasitic resistance draws V / R_p on top; the packs
  // carry the sum, i = i_m + i_p. Returns that battery current.
  double step(double load_current_a, double R_p_ohm, double dt_s, Integrator integrator = Integrator::kEuler);

 private:
  std::vector<BatteryModel> models_;
  std::vector<BatteryState> states_;
};

}  // namespace hilstand
