#pragma once
// What a run produces, as plain rows: the runner hands them to a RunRecorder
// (the SQLite store in production) and the live analysis produces some of them.

#include <optional>
#include <string>
#include <vector>

namespace hilstand {

struct SampleRecord {
  double time_s = 0;               // run time, from the start of the profile
  double test_time_s = 0;          // the cycler's clock
  double setpoint_current_a = 0;   // what was sent for this interval
  double cycler_current_a = 0;
  double battery_current_a = 0;
  double string_voltage_v = 0;
  std::vector<double> pack_voltage_v;
  double parasitic_ohm = 0;        // resistance switched in; 0 = none
};

struct PackEstimateRecord {
  double time_s = 0;
  int pack = 0;  // 1-based, as on the stand
  double soc = 0;
  double soc_std = 0;
  double voltage_est_v = 0;
  double innovation_v = 0;
  double nis = 0;
  bool fused = true;  // false when the measurement was skipped (NaN or gated)
};

struct ParasiticRecord {
  double time_s = 0;
  double i_p_a = 0;
  double R_p_ohm = 0;         // this sample's estimate (Eq. 14)
  double R_p_median_ohm = 0;  // running median since detection (Eq. 15)
};

struct PredictionRecord {
  double time_s = 0;
  double soc_eom_min = 0, soc_eom_median = 0, soc_eom_max = 0;
  double eod_min_s = 0, eod_median_s = 0, eod_max_s = 0;
  std::string verdict;  // safe, unsafe, uncertain
  double probability_complete = 0;
  std::optional<double> R_p_ohm;  // the parasitic load the prediction assumed
};

struct EventRecord {
  double time_s = 0;
  std::string kind;    // relay_switch, detection, cutoff, throttle_rejection, reconnect, error, state_change, ...
  std::string detail;
};

}  // namespace hilstand
