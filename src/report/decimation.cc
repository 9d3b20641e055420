// Min/max decimation of long series (decimation.h, report_data.h).

#include "report/decimation.h"

#include <algorithm>
#include <cmath>
#include <vector>

namespace hilstand::report {
namespace {

template <typename Series>
void keep(std::vector<Series>& v, const std::vector<std::size_t>& idx) {
  std::vector<Series> out;
  out.reserve(idx.size());
  for (auto i : idx) out.push_back(v[i]);
  v = std::move(out);
}

}  // namespace

std::vector<std::size_t> decimation_indices(const std::vector<const std::vector<double>*>& ys,
                                            std::size_t max_points) {
  const std::size_t n = ys.empty() ? 0 : ys.front()->size();
  std::vector<std::size_t> idx;
  const std::size_t per_bucket = 2 + 2 * ys.size();
  const std::size_t buckets = std::max<std::size_t>(1, max_points / per_bucket);
  if (n <= max_points || n <= buckets) {
    idx.resize(n);
    for (std::size_t i = 0; i < n; ++i) idx[i] = i;
    return idx;
  }
  for (std::size_t b = 0; b < buckets; ++b) {
    const std::size_t lo = b * n / buckets, hi = (b + 1) * n / buckets;  // [lo, hi)
    if (lo >= hi) continue;
    const std::size_t first = idx.size();
    idx.push_back(lo);
    for (const auto* y : ys) {
      std::size_t imin = lo, imax = lo;
      for (std::size_t i = lo; i < hi; ++i) {
        const double v = (*y)[i];
        if (!std::isfinite(v)) continue;
        if (!std::isfinite((*y)[imin]) || v < (*y)[imin]) imin = i;
        if (!std::isfinite((*y)[imax]) || v > (*y)[imax]) imax = i;
      }
      idx.push_back(imin);
      idx.push_back(imax);
    }
    idx.push_back(hi - 1);
    std::sort(idx.begin() + static_cast<std::ptrdiff_t>(first), idx.end());
    idx.erase(std::unique(idx.begin() + static_cast<std::ptrdiff_t>(first), idx.end()), idx.end());
  }
  return idx;
}

void decimate(RunData& run, std::size_t max_points) {
  auto& s = run.samples;
  if (s.time_s.size() > max_points) {
    std::vector<const std::vector<double>*> shown = {&s.battery_current_a, &run.power.measured_w};
    for (const auto& v : s.pack_voltage_v) shown.push_back(&v);
    const auto idx = decimation_indices(shown, max_points);
    for (auto* v : {&s.time_s, &s.string_voltage_v, &s.battery_current_a, &s.set_current_a,
                    &s.parasitic_resistance_ohm}) {
      keep(*v, idx);
    }
    for (auto& v : s.pack_voltage_v) keep(v, idx);
    auto& p = run.power;
    for (auto* v : {&p.time_s, &p.measured_w, &p.measured_wh, &p.predicted_w, &p.predicted_wh}) {
      if (!v->empty()) keep(*v, idx);
    }
    run.decimated_series += 2;
  }
  for (auto& e : run.estimates) {
    if (e.time_s.size() <= max_points) continue;
    const auto idx = decimation_indices({&e.soc, &e.soc_std}, max_points);
    keep(e.time_s, idx);
    keep(e.soc, idx);
    keep(e.soc_std, idx);
    ++run.decimated_series;
  }
  auto& q = run.parasitic;
  if (q.time_s.size() > max_points) {
    const auto idx = decimation_indices({&q.i_p_a, &q.R_p_ohm, &q.R_p_median_ohm}, max_points);
    for (auto* v : {&q.time_s, &q.i_p_a, &q.R_p_ohm, &q.R_p_median_ohm}) keep(*v, idx);
    keep(q.episode, idx);
    ++run.decimated_series;
  }
}

}  // namespace hilstand::report
