#pragma once
// Parasitic-load diagnosis (paper Section 5, Eqs. 13-15): a residual between
// the measured battery current and the measured motor (cycler) current, a
// debounced threshold detector on it, and from detection on the parasitic
// current, the parasitic resistance per sample, and its running median.

#include <cstddef>
#include <limits>
#include <optional>
#include <vector>

#include "common/open_circuit.h"
#include "diagnosis/running_median.h"

namespace hilstand {

// A load's start fires when r > threshold for `consecutive_samples` samples in
// a row, its end when r <= threshold for as many in a row. The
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
// The same for the end detector: the expected number of samples until the
// first run of n samples at or below T, with q = P(r <= T). At the nominal
// mean 0 it is the delay to see a load's end; at a load's mean it is the
// interval between false ends (a load split in two).
double expected_samples_to_end(const DetectorSettings& s, double residual_sigma_a, double mean_a);
double expected_false_alarms_per_hour(const DetectorSettings& s, double residual_sigma_a, double sample_period_s);

struct DiagnosisInput {
  double time_s = 0;
  double battery_current_a = 0;  // i*, measured at the packs
  double motor_current_a = 0;    // i_m*, measured at the load (the cycler in the lab)
  double voltage_v = 0;          // V_b*, measured across the string (and so across R_p)
};

// One output per input sample.
struct DiagnosisSample {
  static constexpr double kOpen = kOpenCircuitOhm;

  double time_s = 0;
  double residual_a = 0;                   // r = i* - i_m*
  bool detected = false;                   // a load is present now: from its start alarm to its end alarm
  int episode = 0;                         // 1-based number of the present (or the last) load; 0 before the first
  std::optional<double> detection_time_s;  // k_d of that episode: when the run of exceedances reached n
  std::optional<double> onset_time_s;      // the first sample of that run
  std::optional<double> end_detection_time_s;  // when the last episode's end alarm fired; unset while one is present
  std::optional<double> end_time_s;        // the first sample of the run below T that ended it
  double i_p_a = 0;                        // Eq. 13, while detected; 0 otherwise
  // Eq. 14 this sample: kOpen when no load is detected or r <= T (no R_p is
  // formed from a residual below the threshold).
  double R_p_ohm = kOpen;
  double R_p_median_ohm = kOpen;           // Eq. 15: median over this episode; kOpen between episodes
  std::size_t sample_count = 0;            // R_p values in the median
};

// One detected load, from its start alarm to its end alarm.
struct LoadEpisode {
  int episode = 0;  // 1-based
  double onset_time_s = 0;
  double detection_time_s = 0;
  std::optional<double> end_time_s;            // unset while the load is present
  std::optional<double> end_detection_time_s;
  double R_p_median_ohm = DiagnosisSample::kOpen;  // the episode's last median
  std::size_t sample_count = 0;
};

class ParasiticLoadDiagnoser {
 public:
  explicit ParasiticLoadDiagnoser(DetectorSettings settings = {});

  const DetectorSettings& settings() const { return settings_; }
  DiagnosisSample update(const DiagnosisInput& in);
  const DiagnosisSample& last() const { return last_; }
  // The parasitic current the present load's estimate implies at a given
  // voltage (V / R_p, Eq. 14 read forwards), for a predictor; 0 when no load
  // is detected now (before the first, and after a load's end).
  double parasitic_current_a(double voltage_v) const;
  // Every episode so far, in order; the last one may still be present.
  const std::vector<LoadEpisode>& episodes() const { return episodes_; }
  void reset();

 private:
  DetectorSettings settings_;
  int run_length_ = 0;     // samples in a row on the other side of T than the present state
  double run_start_s_ = 0;
  // Residuals at or below T within an episode, not yet in the median: if the
  // run reaches n they are the load's end and are dropped; if it breaks they
  // were noise and enter the median as open circuits (they rank above V/T,
  // so as V/r they would rank the same while the median is a detected load).
  std::size_t pending_open_ = 0;
  RunningMedian R_p_median_;
  DiagnosisSample last_;
  std::vector<LoadEpisode> episodes_;
};

}  // namespace hilstand
