#pragma once
// A string of packs in series (model/battery_string.h) as the cell a Maccor
// procedure runs on (maccor/execution.h), with no parasitic load: what a dry
// run drives, for `hilstand simulate --procedure` and for an experiment's
// [profile] procedure. It keeps the largest discharge and charge currents the
// procedure set, and when.

#include <algorithm>
#include <utility>

#include "maccor/execution.h"
#include "model/battery_string.h"

namespace hilstand::experiments {

class StringCell : public maccor::Cell {
 public:
  explicit StringCell(BatteryString b) : b_(std::move(b)) {}
  double voltage() const override { return b_.voltage_v(); }
  double voltage_after(double current_a, double dt_s) const override {
    BatteryString next = b_;
    next.step(current_a, BatteryString::kOpen, dt_s);
    return next.voltage_v();
  }
  void advance(double current_a, double dt_s) override {
    if (current_a > largest_discharge_a_) largest_discharge_a_ = current_a, largest_discharge_at_s_ = t_s_;
    if (-current_a > largest_charge_a_) largest_charge_a_ = -current_a, largest_charge_at_s_ = t_s_;
    b_.step(current_a, BatteryString::kOpen, dt_s);
    t_s_ += dt_s;
  }
  // The lowest pack's.
  double soc() const override {
    double lowest = 1;
    for (std::size_t k = 0; k < b_.size(); ++k) lowest = std::min(lowest, b_.pack_soc(k));
    return lowest;
  }

  double largest_discharge_a() const { return largest_discharge_a_; }
  double largest_discharge_at_s() const { return largest_discharge_at_s_; }
  double largest_charge_a() const { return largest_charge_a_; }
  double largest_charge_at_s() const { return largest_charge_at_s_; }

 private:
  BatteryString b_;
  double t_s_ = 0;
  double largest_discharge_a_ = 0, largest_discharge_at_s_ = 0;
  double largest_charge_a_ = 0, largest_charge_at_s_ = 0;
};

}  // namespace hilstand::experiments
