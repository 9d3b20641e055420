#pragma once
// The runner speaks the store's row types (src/store/records.h): what it
// measures and what the live analysis produces are recorded as they are.

#include "store/records.h"

namespace hilstand {

using store::EstimateRow;
using store::EventKind;
using store::EventRow;
using store::ParasiticRow;
using store::PredictionRow;
using store::RunOutcome;
using store::SampleRow;

}  // namespace hilstand
