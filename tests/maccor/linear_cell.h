#pragma once
// A cell whose answers can be worked out by hand, for the tests of what runs
// a procedure (execution_test.cc, shadow_test.cc).

#include "maccor/execution.h"

namespace hilstand::maccor {

// V = 3.0 + 1.2 * SOC - R * I, the current of the last tick acting through R
// after it (the state: the charge and the last current), 1 Ah.
class LinearCell : public Cell {
 public:
  static constexpr double kCapacityAh = 1.0, kR = 0.05;
  explicit LinearCell(double soc) : soc_(soc) {}
  double voltage() const override { return v(soc_, i_); }
  double voltage_after(double current_a, double dt_s) const override {
    return v(soc_ - current_a * dt_s / 3600.0 / kCapacityAh, current_a);
  }
  void advance(double current_a, double dt_s) override {
    soc_ -= current_a * dt_s / 3600.0 / kCapacityAh;
    i_ = current_a;
  }
  double soc() const override { return soc_; }

 private:
  static double v(double soc, double i) { return 3.0 + 1.2 * soc - kR * i; }
  double soc_;
  double i_ = 0;
};

}  // namespace hilstand::maccor
