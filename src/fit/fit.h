#pragma once
// Parameter identification for the equivalent-circuit model (hilstand fit):
// the model simulated along each data set's recorded current, its terminal
// voltage compared with the measured one, and the squared differences
// minimised over the free parameters by Ceres Solver (Levenberg-Marquardt,
// automatic derivatives through model/equations.h). Method, bounds,
// uncertainty and identifiability: README.md beside this file.

#include <array>
#include <cstddef>
#include <functional>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "model/battery_model.h"

namespace hilstand::fit {

// The model's 15 parameters, in the order of the battery files.
enum class Param {
  kQMax, kCMax, kCb0, kCb1, kCb2, kCb3, kRs, kCs, kRcp0, kRcp1, kRcp2, kCcp0, kCcp1, kCcp2, kRself
};
inline constexpr std::size_t kParamCount = 15;
std::string_view param_name(Param p);             // "q_max", as a battery file spells it
std::string_view param_unit(Param p);             // "C", "F", "ohm" or "" (dimensionless)
std::optional<Param> parse_param(std::string_view name);
double get(const BatteryParams& p, Param which);
void set(BatteryParams& p, Param which, double value);
std::vector<Param> all_params();

// "q_max,R_s" or "all". Throws InputError naming `option` and the bad name.
std::vector<Param> parse_free_list(std::string_view list, std::string_view option = "--free");

// One recorded discharge (or charge). Row k's current flowed over the interval
// ending at row k (a logger's convention, and the store's: the simulated rig
// steps, then samples); the model's state at the first row is the initial one.
struct DataSet {
  std::string name;
  std::string source;   // a file path, or "run 4 pack 1 in results.db"
  std::string sha256;   // of the source (the file, or the run's samples as read)
  std::vector<double> time_s;
  std::vector<double> current_a;  // discharge positive
  std::vector<double> voltage_v;  // measured terminal voltage
  std::optional<double> initial_soc;  // known; nullopt: an extra parameter of this set
  std::optional<double> initial_soc_start;  // where a free initial SOC starts (default 1)
  bool rest_at_start = true;  // RC pairs discharged at the first row; false: q_cp, q_cs free too
  // Rows the fit must not see (empty: none): the model is simulated through
  // them, so the state carries on, but their residuals do not count. The
  // held-out checks predict them (SetResult::held_out_rmse_v).
  std::vector<bool> held_out;

  bool is_held_out(std::size_t row) const { return row < held_out.size() && held_out[row]; }
};

struct FitOptions {
  std::vector<Param> free = {Param::kQMax, Param::kRs};
  int max_iterations = 200;
  Integrator integrator = Integrator::kEuler;
  // Identifiability thresholds (README.md, "Identifiability").
  double max_relative_sigma = 0.5;
  double max_abs_correlation = 0.99;
  // Called after each solver iteration: iteration number, cost (half the sum of squares, V^2).
  std::function<void(int, double)> progress;
};

struct ParamResult {
  Param param{};
  double start = 0;
  double fitted = 0;
  // 1-sigma from white residuals, s^2 (J^T J)^-1: a lower bound when the
  // residuals are correlated (model error, drift). NaN when the data cannot
  // determine it at all.
  double sigma = 0;
  // 1-sigma that does not assume white residuals: the sandwich estimate with
  // the Newey-West (Bartlett) correction for residual autocorrelation
  // (README.md, "Uncertainty"). NaN where `sigma` is.
  double sigma_hac = 0;
  // The identifiability analysis' figures, for choosing what to hold:
  double null_component = 0;   // largest |component| in a null-space eigenvector (0: none)
  double relative_sigma = 0;   // sigma / |fitted| (NaN without a sigma)
  bool identifiable = true;
  std::string why;   // when not identifiable: the reason
};

struct SetResult {
  std::string name;
  double initial_soc = 1;
  bool initial_soc_free = false;
  double initial_soc_sigma = 0;
  double initial_soc_sigma_hac = 0;
  double rmse_v = 0;           // over the rows the fit saw
  double held_out_rmse_v = 0;  // over the held-out rows (NaN when there are none)
  std::size_t fitted_rows = 0, held_out_rows = 0;
  std::vector<double> modelled_v;  // the fitted model's voltage at each row
};

struct SolverSummary {
  std::string name;         // "Ceres Solver 2.1.0, Levenberg-Marquardt, automatic derivatives"
  int iterations = 0;
  std::string termination;  // "CONVERGENCE", "NO_CONVERGENCE", "FAILURE", ...
  bool usable = false;      // Ceres found a solution (converged or stopped at the iteration limit)
  double initial_cost = 0, final_cost = 0;
  double time_s = 0;
  std::string brief;        // Ceres' one-line report
};

struct FitResult {
  BatteryParams start;
  BatteryParams fitted;
  std::vector<ParamResult> params;  // the free ones, in the order asked
  std::vector<SetResult> sets;
  double start_rmse_v = 0;  // the start's RMSE over every row the fit saw, of every set
  double rmse_v = 0;        // the fit's
  double residual_sigma_v = 0;  // sqrt(sum of squares / (rows - free parameters))
  bool covariance_rank_deficient = false;
  int hac_lag = 0;             // the Bartlett window of sigma_hac, in rows
  double residual_lag1_autocorrelation = 0;  // of the fitted rows' residuals, pooled over the sets
  SolverSummary solver;
  std::vector<std::string> problems;  // check_params on the fitted set; empty when it is physical
};

// Fits `start`'s free parameters to every data set at once. Throws InputError
// for unusable input (no rows, mismatched lengths, a time going back, an
// initial SOC outside 0..1, a start that fails check_params).
FitResult fit(const std::vector<DataSet>& sets, const BatteryParams& start, const FitOptions& options);

// Problems of a parameter set with the region the fit keeps to, sampled on a
// fine SOC grid (0..1 in steps of 0.005): C_b, C_cp, R_cp positive, the
// open-circuit voltage positive and strictly increasing with SOC (q_max >=
// C_max), both time constants positive. Empty when the set is inside.
std::vector<std::string> region_problems(const BatteryParams& p);

// The model's voltage at each row of `time_s`/`current_a` from state `x0`
// (same conventions as the fit); the state at the last row in `final_state`.
std::vector<double> simulate_voltage(const BatteryParams& p, const std::vector<double>& time_s,
                                     const std::vector<double>& current_a, const BatteryState& x0,
                                     Integrator integrator = Integrator::kEuler, BatteryState* final_state = nullptr);
// The initial state of a set: at rest at its initial SOC (1 when not given).
BatteryState initial_state(const BatteryParams& p, const DataSet& set);
double rmse_v(const std::vector<double>& modelled_v, const std::vector<double>& measured_v);
// A data set's series as the text its SHA-256 is taken of when it has no file
// of its own (a stored run): "time_s,current_a,voltage_v" and one line a row,
// each number in the shortest form that reads back to the same double.
std::string series_text(const DataSet& set);

// A discharge the model makes with known parameters, for tests, benchmarks and
// the held-out checks: the true current drives the model from rest at
// `initial_soc`; the set records that current plus Gaussian noise of
// `current_noise_a` and the voltage plus `voltage_noise_v` (seeded, so a seed
// gives the same set). The set's initial SOC is `initial_soc` (known).
DataSet synthetic_data_set(std::string name, const BatteryParams& truth, const std::vector<double>& time_s,
                           const std::vector<double>& current_a, double initial_soc, double voltage_noise_v,
                           double current_noise_a, unsigned seed);

}  // namespace hilstand::fit
