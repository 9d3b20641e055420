#include "fit/identify.h"

#include <algorithm>
#include <cmath>

namespace hilstand::fit {
namespace {

// How badly the analysis flags `r`: a direction the data cannot see at all
// ranks above any sigma; among the rest the relative sigma decides.
double badness(const ParamResult& r) {
  if (r.null_component > 0.1 || std::isnan(r.sigma)) return 10.0 + r.null_component;
  return std::isfinite(r.relative_sigma) ? r.relative_sigma : 9.0;
}

bool all_identified(const FitResult& r) {
  return std::all_of(r.params.begin(), r.params.end(), [](const ParamResult& p) { return p.identifiable; });
}

}  // namespace

IdentifiedFit fit_identifiable(const std::vector<DataSet>& sets, const BatteryParams& start,
                               const FitOptions& options, int max_fits) {
  IdentifiedFit out;
  out.free = options.free;
  FitOptions o = options;
  for (;;) {
    o.free = out.free;
    o.max_iterations = options.max_iterations;
    out.result = fit(sets, start, o);
    ++out.fits;
    if (all_identified(out.result) || out.fits >= max_fits) return out;
    // Analyse at the fitted point (the start when the fit left the region:
    // the analysis needs a physical point) without solving, one hold at a time.
    const bool at_fit = out.result.problems.empty() && out.result.solver.usable;
    const BatteryParams point = at_fit ? out.result.fitted : start;
    std::vector<DataSet> at = sets;
    for (std::size_t d = 0; d < at.size() && at_fit; ++d) at[d].initial_soc_start = out.result.sets[d].initial_soc;
    FitResult analysis = out.result;
    o.max_iterations = 0;
    o.progress = nullptr;
    while (!out.free.empty() && !all_identified(analysis)) {
      const auto worst = std::max_element(analysis.params.begin(), analysis.params.end(),
                                          [](const ParamResult& a, const ParamResult& b) {
                                            if (a.identifiable != b.identifiable) return a.identifiable;
                                            return badness(a) < badness(b);
                                          });
      out.held.push_back({worst->param, get(start, worst->param), worst->why});
      out.free.erase(std::find(out.free.begin(), out.free.end(), worst->param));
      o.free = out.free;
      analysis = fit(at, point, o);
    }
    if (out.free.empty()) {
      o.free.clear();
      o.max_iterations = options.max_iterations;
      o.progress = options.progress;
      out.result = fit(sets, start, o);
      ++out.fits;
      return out;
    }
    o.progress = options.progress;
  }
}

}  // namespace hilstand::fit
