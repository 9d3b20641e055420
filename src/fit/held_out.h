#pragma once
// Generalization, measured: a parameter set fitted on some data must predict
// data the fit never saw. These split data into what the fit sees and what it
// predicts, fit, and measure the prediction (README.md, "Held-out figures").

#include <functional>
#include <string>
#include <vector>

#include "fit/fit.h"

namespace hilstand::fit {

struct HeldOutCase {
  std::string how;                // what was fitted and what predicted, in words
  double fit_rmse_v = 0;          // over the rows the fit saw
  double held_out_rmse_v = 0;     // over the rows it predicted
  std::size_t fitted_rows = 0, held_out_rows = 0;
  FitResult result;
};

// Fits the first `fraction` of the rows and predicts the rest, the model's
// state carried on from the fitted part (one simulation through the file).
HeldOutCase hold_out_tail(DataSet set, const BatteryParams& start, const FitOptions& options, double fraction);

// Cuts the rows into `blocks` equal blocks, fits the even ones (1st, 3rd, ...)
// and predicts the odd ones, the state carried on through every block.
HeldOutCase hold_out_alternate_blocks(DataSet set, const BatteryParams& start, const FitOptions& options,
                                      std::size_t blocks);

// Fits `train` and predicts every set of `test` from its own initial state
// (its initial SOC must be known) with the fitted parameters.
HeldOutCase hold_out_sets(const std::vector<DataSet>& train, const std::vector<DataSet>& test,
                          const BatteryParams& start, const FitOptions& options);

// One held-out file predicted by the start parameters and by the fitted ones.
struct Validation {
  std::string name, source;
  std::size_t rows = 0;
  double start_rmse_v = 0, fitted_rmse_v = 0;
  double start_initial_soc = 1, fitted_initial_soc = 1;
  bool initial_soc_fitted = false;  // unknown in the file: fitted alone, for each parameter set
};

// Runs `start` and `fitted` along each set (rows the fit never saw). A set
// whose initial SOC is unknown has it fitted alone for each parameter set
// (every model parameter held), so the comparison is of the parameters.
std::vector<Validation> validate_on(const std::vector<DataSet>& sets, const BatteryParams& start,
                                    const BatteryParams& fitted, const FitOptions& options);

// A discharge of `truth` from rest at `initial_soc`, a row every dt_s with
// `current_a(t)` flowing, until the model's voltage reaches `cutoff_v` or
// `max_s`; recorded with noise as synthetic_data_set does.
DataSet simulated_discharge(std::string name, const BatteryParams& truth, const std::function<double(double)>& current_a,
                            double dt_s, double cutoff_v, double max_s, double initial_soc, double voltage_noise_v,
                            double current_noise_a, unsigned seed);

}  // namespace hilstand::fit
