#pragma once
// The online prognoser (paper Sections 3-6 together): fed every 10 Hz sample of
// a run, it steps one UKF per pack (estimation/pack_estimator.h) and the
// parasitic-load diagnoser (diagnosis/parasitic_load.h) on every sample, and
// at every prediction interval predicts the end of the mission from the packs'
// beliefs: the sigma-point bounds and verdict (predictor.h), the completion
// probability (completion_probability.h), under the parasitic load the
// diagnoser sees present at that sample (none before a load's start and after
// its end; a load that comes back is a new episode with its own estimate).
//
// The per-sample part is cheap (two UKF steps and a median push: about a
// microsecond); the prediction is not (milliseconds). A real-time caller sets
// PrognoserSettings::predict_inline = false, takes snapshot() when
// PrognoserOutput::prediction_due says so, and runs MissionPredictor::predict
// on the copy in a worker thread with its own MissionPredictor, so the 10 Hz
// loop is never delayed. An offline caller (hilstand prognose) leaves
// predict_inline on and gets the prediction in the output of the sample.

#include <cstddef>
#include <limits>
#include <optional>
#include <span>
#include <vector>

#include "demand/power_demand.h"
#include "diagnosis/parasitic_load.h"
#include "estimation/pack_estimator.h"
#include "model/battery_model.h"
#include "prognosis/completion_probability.h"
#include "prognosis/predictor.h"

namespace hilstand {

struct PrognoserSettings {
  // Predictions at plan times 0, interval, 2·interval, ... (the first sample at
  // or after each), up to the end of the plan.
  double prediction_interval_s = 30.0;
  // Run time at which the plan starts (plan time = run time - plan_start_s).
  double plan_start_s = 0.0;
  // ± fraction of the median demand for the lower and upper bounds; nullopt:
  // the demand's own (the plan's [uncertainty], 0.30 by default).
  std::optional<double> load_bound_fraction;
  DetectorSettings detector;  // threshold and debounce of the parasitic-load detector
  // The packs' SOC at the start. The run starts from a known full charge, so
  // the initial spread is small: 0.02 (1 sigma), not the estimator's 0.25 for
  // an unknown SOC, which would spread the first predictions from empty to full.
  double initial_soc = 1.0;
  double initial_soc_std = 0.02;
  std::optional<double> voltage_noise_v;  // per-pack UKF measurement noise; nullopt: default_pack_settings
  PredictorOptions predictor;             // dt, cut-off per pack, sigma-point combination
  CompletionOptions completion;           // samples (0: no probability), seed, load distribution
  bool predict_inline = true;             // false: update() only flags that a prediction is due
  bool predict = true;                    // false: estimates and diagnosis only (a run with no plan)
};

// One sample of the run. Logger's convention (as PackSample): the voltages are
// measured at time_s, the currents are what flowed over the interval ending there.
struct PrognoserInput {
  double time_s = 0;
  double battery_current_a = 0;  // i*, through the packs
  double motor_current_a = 0;    // i_m*, at the load (the cycler)
  std::span<const double> pack_voltage_v;  // one per pack, in string order; the string voltage is their sum
};

// What the prediction step needs, copied out of the prognoser at one sample.
struct PrognoserSnapshot {
  double time_s = 0;       // run time of the sample
  double plan_time_s = 0;  // t_p
  std::vector<PackBelief> packs;
  bool detected = false;
  double R_p_ohm = std::numeric_limits<double>::infinity();  // the present episode's median; infinity when none
};

struct PrognosisReport {
  double time_s = 0;       // run time of the prediction
  double plan_time_s = 0;  // t_p (Prediction::time_s)
  Prediction bounds;       // SOC at end of mission, end of discharge, verdict
  // Probability of completing the plan; NaN when CompletionOptions::samples is 0.
  double probability = std::numeric_limits<double>::quiet_NaN();
  CompletionEstimate completion;
  bool detected = false;  // a parasitic load was detected by then
  double R_p_ohm = std::numeric_limits<double>::infinity();  // the parasitic resistance assumed
};

// The prediction step on its own: owns the demand and the predictors' buffers,
// so one instance per thread. predict() allocates only while its buffers grow.
class MissionPredictor {
 public:
  MissionPredictor(PowerDemand demand, PredictorOptions predictor, CompletionOptions completion);

  PrognosisReport predict(const PrognoserSnapshot& s);
  const PowerDemand& demand() const { return demand_; }

 private:
  PowerDemand demand_;
  Predictor predictor_;
  CompletionEstimator completion_;
  bool with_probability_;
};

struct PrognoserOutput {
  double time_s = 0;
  std::vector<PackEstimate> packs;  // this sample's estimate of each pack
  DiagnosisSample diagnosis;
  bool prediction_due = false;              // this sample is a prediction time
  std::optional<PrognosisReport> prediction;  // set when due and predict_inline
};

class Prognoser {
 public:
  // One parameter set per pack, in string order. demand: the string's median
  // demand along the plan (its bounds are replaced by load_bound_fraction if set).
  Prognoser(std::vector<BatteryParams> packs, const PowerDemand& demand, PrognoserSettings settings = {});

  // Steps every pack's estimator and the diagnoser. Throws std::invalid_argument
  // when the number of voltages is not the number of packs. The reference stays
  // valid until the next call; nothing is allocated per sample except the
  // inline prediction.
  const PrognoserOutput& update(const PrognoserInput& in);

  // The beliefs at the last sample (allocates: once per prediction).
  PrognoserSnapshot snapshot();
  // The prediction from a snapshot, on this prognoser's own MissionPredictor.
  // Not to be called concurrently with itself; for a worker thread, give the
  // worker its own MissionPredictor (make_mission_predictor()).
  PrognosisReport predict_now(const PrognoserSnapshot& s) { return predictor_.predict(s); }
  MissionPredictor make_mission_predictor() const;

  std::size_t pack_count() const { return estimators_.size(); }
  const PrognoserSettings& settings() const { return settings_; }
  const PowerDemand& demand() const { return predictor_.demand(); }
  const PrognoserOutput& last() const { return out_; }

 private:
  PrognoserSettings settings_;
  std::vector<PackEstimator> estimators_;
  ParasiticLoadDiagnoser diagnoser_;
  MissionPredictor predictor_;
  double next_prediction_s_ = 0;  // plan time of the next prediction
  PrognoserOutput out_;
};

}  // namespace hilstand
