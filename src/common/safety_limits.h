#pragma once
// A run's safety limits, per pack: read from the experiment's [safety] table
// (experiments::Experiment::safety), enforced by the runner in software
// (RunPlan::limits) and programmed, per string and with margins, into the
// cycler's own limits (the runner's prepare step), so the battery is
// protected even when the controller dies. One type from the file to the
// runner; the MacNet adapter turns the cycler's share into (6,10) fields.

#include <chrono>

namespace hilstand {

struct SafetyLimits {
  double pack_min_voltage_v = 17.0;  // the paper's per-pack cut-off: ends the run as planned
  double pack_max_voltage_v = 21.25;
  double max_discharge_current_a = 100.0;
  double max_charge_current_a = 0.0;  // 0: no charging
  std::chrono::milliseconds watchdog{2000};  // the cycler's direct-mode watchdog
  // [safety] on_controller_loss: what the run's guardian does to the cycler
  // channel when the controller dies. "stop" (the default, false here): it
  // suspends the channel over its own link, so a waveform stops at once (in
  // direct mode the watchdog would stop it anyway, later). "play_on" (true):
  // the channel is left alone and a waveform plays to its end or its cut-off.
  // Either way the guardian opens every relay.
  bool play_on_controller_loss = false;
};

}  // namespace hilstand
