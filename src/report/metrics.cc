#include "report/metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace hilstand::report {
namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
}

EodMetrics eod_metrics(std::span<const EodPrediction> predictions, double true_eod_s, const MetricsOptions& options) {
  EodMetrics m;
  m.true_eod_s = true_eod_s;
  m.options = options;
  std::vector<EodPrediction> sorted;
  for (const auto& p : predictions) {
    if (p.time_s < true_eod_s) sorted.push_back(p);
  }
  std::stable_sort(sorted.begin(), sorted.end(), [](const auto& a, const auto& b) { return a.time_s < b.time_s; });

  double abs_sum = 0;
  std::size_t finite = 0;
  for (const auto& p : sorted) {
    EodErrorPoint e;
    e.time_s = p.time_s;
    e.eod_median_s = p.eod_median_s;
    e.true_rul_s = true_eod_s - p.time_s;
    if (std::isfinite(p.eod_median_s)) {
      e.error_s = p.eod_median_s - true_eod_s;
      e.predicted_rul_s = p.eod_median_s - p.time_s;
      e.relative_error = e.error_s / e.true_rul_s;
      e.in_alpha_cone = e.predicted_rul_s >= (1 - options.alpha) * e.true_rul_s &&
                        e.predicted_rul_s <= (1 + options.alpha) * e.true_rul_s;
      e.in_ph_bounds = std::abs(e.error_s) <= options.ph_alpha * true_eod_s;
      abs_sum += std::abs(e.error_s);
      ++finite;
    } else {
      e.error_s = e.predicted_rul_s = e.relative_error = kNaN;
      ++m.beyond_horizon;
    }
    // A NaN bound means "no cut-off before the horizon": the upper bound is open.
    const bool lower_ok = !std::isfinite(p.eod_min_s) ? false : p.eod_min_s <= true_eod_s;
    const bool upper_ok = !std::isfinite(p.eod_max_s) || p.eod_max_s >= true_eod_s;
    e.bounds_contain_truth = lower_ok && upper_ok;
    m.points.push_back(e);
  }
  m.mean_abs_error_s = finite > 0 ? abs_sum / static_cast<double>(finite) : kNaN;
  if (m.points.empty()) return m;

  const double t_P = m.points.front().time_s;
  m.t_lambda_s = t_P + options.lambda * (true_eod_s - t_P);
  const EodErrorPoint* at_lambda = nullptr;
  for (const auto& e : m.points) {
    if (e.time_s <= *m.t_lambda_s + 1e-9) at_lambda = &e;
  }
  if (at_lambda != nullptr) {
    m.t_lambda_prediction_s = at_lambda->time_s;
    m.alpha_lambda_ok = at_lambda->in_alpha_cone;
  }

  // Walk back from the last prediction while every prediction is within the bounds.
  std::optional<std::size_t> first_of_tail;
  for (std::size_t i = m.points.size(); i-- > 0;) {
    if (!m.points[i].in_ph_bounds) break;
    first_of_tail = i;
  }
  if (first_of_tail) {
    m.ph_start_s = m.points[*first_of_tail].time_s;
    m.prognostic_horizon_s = true_eod_s - *m.ph_start_s;
  }
  return m;
}

std::optional<bool> verdict_correct(Verdict verdict, bool completed) {
  switch (verdict) {
    case Verdict::kSafe: return completed;
    case Verdict::kUnsafe: return !completed;
    case Verdict::kUncertain: break;
  }
  return std::nullopt;
}

namespace {

void count(VerdictTally& t, std::optional<bool> ok) {
  if (!ok) {
    ++t.undecided;
  } else if (*ok) {
    ++t.right;
  } else {
    ++t.wrong;
  }
}

}  // namespace

VerdictTally tally_verdicts(std::span<const Verdict> verdicts, bool completed) {
  VerdictTally t;
  for (const Verdict v : verdicts) count(t, verdict_correct(v, completed));
  return t;
}

Calibration calibration(std::span<const ProbabilityForecast> forecasts, std::size_t bins) {
  Calibration c;
  bins = std::max<std::size_t>(bins, 1);
  c.bins.resize(bins);
  std::vector<double> p_sum(bins, 0.0), o_sum(bins, 0.0);
  double brier_sum = 0;
  for (const auto& f : forecasts) {
    if (!std::isfinite(f.probability)) continue;
    const double p = std::clamp(f.probability, 0.0, 1.0);
    const double o = f.completed ? 1.0 : 0.0;
    brier_sum += (p - o) * (p - o);
    ++c.count;
    const auto b = std::min(bins - 1, static_cast<std::size_t>(p * static_cast<double>(bins)));
    ++c.bins[b].count;
    p_sum[b] += p;
    o_sum[b] += o;
  }
  c.brier_score = c.count > 0 ? brier_sum / static_cast<double>(c.count) : kNaN;
  for (std::size_t b = 0; b < bins; ++b) {
    auto& bin = c.bins[b];
    bin.lower = static_cast<double>(b) / static_cast<double>(bins);
    bin.upper = static_cast<double>(b + 1) / static_cast<double>(bins);
    const auto n = static_cast<double>(bin.count);
    bin.mean_probability = bin.count > 0 ? p_sum[b] / n : kNaN;
    bin.observed_fraction = bin.count > 0 ? o_sum[b] / n : kNaN;
  }
  return c;
}

}  // namespace hilstand::report
