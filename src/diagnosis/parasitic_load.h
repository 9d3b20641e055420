#pragma once
// Parasitic-load diagnosis (paper Section 5, Eqs. 13-15): a residual between
// the measured battery current and the measured motor (cycler) current, a
// debounced threshold detector on it, and from detection on the parasitic
// current, the parasitic resistance per sample, and its running median.

#include <cstddef>
#include <limits>
#include <optional>

#include "diagnosis/running_median.h"

namespace hilstand {

// Fires when r > threshold for `consecutive_samples` samples in a row. The
// defaults are tune_detector() for 1 A of white noise on each current sensor
// (residual sigma 1.41 A, the top of the paper's Fig. 8 range), the smallest
// fault of interest (10 ohm at the 34 V string cut-off: 3.4 A), 10 Hz, and at
// most one false alarm in 1000 hours; see src/diagnosis/README.md.
struct DetectorSettings {
  double threshold_a = 1.7;     // T
  int consecutive_samples = 8;  // n
};

// What the detector must achieve, for tune_detector().
struct DetectorTuning {
  double residual_sigma_a = 0;          // noise of r = i* - i_m*, nominal (sqrt(s_i^2 + s_im^2) for independent sensors)
  double min_parasitic_current_a = 0;   // the smallest i_p that must be detected
  double sample_period_s = 0.1;
  double false_alarms_per_hour = 1e-3;  // the most acceptable on nominal noise
};

// T halfway between the nominal residual (0) and the smallest fault, so one
// sample is as likely to miss as to false-alarm; then the smallest n that
// keeps the expected false-alarm rate (white Gaussian residual) at or below
// the target.
DetectorSettings tune_detector(const DetectorTuning& tuning);

// For white Gaussian residual noise with standard deviation sigma and mean
// mean_a: the expected number of samples until the first run of n samples
// above T, (1 - q^n) / ((1 - q) q^n) with q = P(r > T).
double expected_samples_to_alarm(const DetectorSettings& s, double residual_sigma_a, double mean_a);
double expected_false_alarms_per_hour(const DetectorSettings& s, double residual_sigma_a, double sample_period_s);

struct DiagnosisInput {
  double time_s = 0;
  double battery_current_a = 0;  // i*, measured at the packs
  double motor_current_a = 0;    // i_m*, measured at the load (the cycler in the lab)
  double voltage_v = 0;          // V_b*, measured across the string (and so across R_p)
};

// One output per input sample.
struct DiagnosisSample {
  static constexpr double kOpen = std::numeric_limits<double>::infinity();

  double time_s = 0;
  double residual_a = 0;                   // r = i* - i_m*
  bool detected = false;                   // latched: the paper's fault is persistent
  std::optional<double> detection_time_s;  // k_d: when the run of exceedances reached n
  std::optional<double> onset_time_s;      // the first sample of that run
  double i_p_a = 0;                        // Eq. 13, from detection on; 0 before
  double R_p_ohm = kOpen;                  // Eq. 14 this sample (kOpen before detection or when i_p <= 0)
  double R_p_median_ohm = kOpen;           // Eq. 15: median since detection
  std::size_t sample_count = 0;            // R_p values in the median
};

class ParasiticLoadDiagnoser {
 public:
  explicit ParasiticLoadDiagnoser(DetectorSettings settings = {});

  const DetectorSettings& settings() const { return settings_; }
  DiagnosisSample update(const DiagnosisInput& in);
  const DiagnosisSample& last() const { return last_; }
  // The parasitic current the estimate implies at a given voltage (V / R_p,
  // Eq. 14 read forwards), for a predictor; 0 before detection.
  double parasitic_current_a(double voltage_v) const;
  void reset();

 private:
  DetectorSettings settings_;
  int run_length_ = 0;
  double run_start_s_ = 0;
  RunningMedian R_p_median_;
  DiagnosisSample last_;
};

}  // namespace hilstand
