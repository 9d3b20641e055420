#pragma once
// Prognostic performance metrics of a run whose outcome is known (pure
// functions, no I/O). For a run that reached the cut-off, how good the
// end-of-discharge (EOD) predictions were, in the standard offline metrics of
// Saxena, Celaya, Saha, Saha and Goebel, "Metrics for offline evaluation of
// prognostic performance", IJPHM 1 (2010): prediction error, alpha-lambda
// accuracy and prognostic horizon. For every run with a known outcome, whether
// each verdict was right, and the calibration of the completion probability
// (Brier score and a reliability table).
//
// Times are run times in seconds from the start of the run; an EOD prediction
// is the predicted run time of the cut-off, so the remaining useful life is
// RUL = EOD - t_p.

#include <cstddef>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "common/verdict.h"

namespace hilstand::report {

struct MetricsOptions {
  // alpha-lambda: at t_lambda = t_P + lambda (t_EOD - t_P) the predicted RUL must
  // lie within (1 -+ alpha) of the true RUL (a cone narrowing to the EOD).
  double alpha = 0.2;
  double lambda = 0.5;
  // Prognostic horizon: a prediction is accurate when its EOD lies within
  // +- ph_alpha * t_EOD of the true EOD (Saxena's alpha-bounds, constant width).
  double ph_alpha = 0.2;
};

// One EOD prediction: its time and the predicted cut-off time (median and
// bounds). eod_*_s is NaN when the predictor saw no cut-off before its horizon.
struct EodPrediction {
  double time_s = 0;
  double eod_min_s = 0, eod_median_s = 0, eod_max_s = 0;
};

struct EodErrorPoint {
  double time_s = 0;
  double eod_median_s = 0;
  double error_s = 0;        // eod_median_s - true EOD: positive means predicted too late (optimistic)
  double true_rul_s = 0;     // t_EOD - t_p
  double predicted_rul_s = 0;
  double relative_error = 0;  // error_s / true_rul_s
  bool in_alpha_cone = false;     // (1-alpha) RUL* <= RUL <= (1+alpha) RUL*
  bool in_ph_bounds = false;      // |error| <= ph_alpha * t_EOD
  bool bounds_contain_truth = false;  // eod_min <= t_EOD <= eod_max
};

struct EodMetrics {
  double true_eod_s = 0;
  MetricsOptions options;
  std::vector<EodErrorPoint> points;  // predictions made before the cut-off, in time order
  // alpha-lambda: t_lambda and the prediction evaluated there (the last one at or
  // before t_lambda); nullopt when there is no prediction before the cut-off.
  std::optional<double> t_lambda_s;
  std::optional<double> t_lambda_prediction_s;
  std::optional<bool> alpha_lambda_ok;
  // Prognostic horizon t_EOD - t_i, t_i the first prediction time from which
  // every later prediction is within the PH bounds (Saxena takes the first
  // entry into the bounds; requiring it to stay is the stricter reading).
  // nullopt when the last prediction is outside the bounds.
  std::optional<double> prognostic_horizon_s;
  std::optional<double> ph_start_s;
  double mean_abs_error_s = 0;  // over points with a finite EOD; NaN when none
  std::size_t beyond_horizon = 0;  // predictions that saw no cut-off (eod NaN): never accurate
};

// Predictions at or after true_eod_s are ignored (they cannot be made); order
// does not matter.
EodMetrics eod_metrics(std::span<const EodPrediction> predictions, double true_eod_s, const MetricsOptions& options = {});

// Whether a verdict was right given the outcome: kSafe is right when the
// mission completed, kUnsafe when it did not; kUncertain commits to neither
// and is nullopt.
std::optional<bool> verdict_correct(Verdict verdict, bool completed);

struct VerdictTally {
  std::size_t right = 0, wrong = 0, undecided = 0;
};
VerdictTally tally_verdicts(std::span<const Verdict> verdicts, bool completed);

// One forecast of the completion probability and what happened.
struct ProbabilityForecast {
  double probability = 0;  // 0..1
  bool completed = false;
};

struct ReliabilityBin {
  double lower = 0, upper = 0;  // [lower, upper); the last bin includes 1
  std::size_t count = 0;
  double mean_probability = 0;   // NaN when empty
  double observed_fraction = 0;  // fraction completed; NaN when empty
};

struct Calibration {
  std::size_t count = 0;  // forecasts with a finite probability
  double brier_score = 0;  // mean (p - o)^2, o = 1 when completed; NaN when count is 0
  std::vector<ReliabilityBin> bins;
};

// Forecasts whose probability is NaN are skipped. `bins` equal-width bins on [0, 1].
Calibration calibration(std::span<const ProbabilityForecast> forecasts, std::size_t bins = 5);

}  // namespace hilstand::report
