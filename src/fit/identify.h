#pragma once
// What the data identify, and only that, fitted: the free parameters the
// identifiability analysis flags (fit.h, README.md "Identifiability") are held
// at their start values and the rest fitted again, until every parameter
// still free is identified.

#include <string>
#include <vector>

#include "fit/fit.h"

namespace hilstand::fit {

struct HeldParam {
  Param param{};
  double value = 0;  // the start's, at which it is held
  std::string why;   // the analysis' reason
};

struct IdentifiedFit {
  FitResult result;             // the last fit: its params are the ones left free
  std::vector<Param> free;      // what was left free
  std::vector<HeldParam> held;  // what was held, in the order it was dropped
  int fits = 0;                 // full fits run (each after holding more)
};

// Fits options.free; while the analysis flags any free parameter, holds the
// worst flagged one at its start value (a direction the data cannot see at
// all first, then the largest relative sigma), analyses again at the same
// point without solving, and when none is flagged fits the rest again from
// the start. Stops after `max_fits` full fits (the last result may then still
// flag some).
IdentifiedFit fit_identifiable(const std::vector<DataSet>& sets, const BatteryParams& start,
                               const FitOptions& options, int max_fits = 5);

}  // namespace hilstand::fit
