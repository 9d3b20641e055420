#include "fit/fit.h"

#include <ceres/ceres.h>
#include <fmt/format.h>

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <random>

#include "common/error.h"
#include "model/battery_file.h"
#include "fit/region.h"
#include "fit/covariance.h"
#include "fit/uncertainty.h"
#include "model/equations.h"

namespace hilstand::fit {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
using detail::ConstraintPenalty;
using detail::FitParams;
using detail::kFitFields;

struct ParamInfo {
  std::string_view name;
  std::string_view unit;
  double BatteryParams::*field;
};

constexpr std::array<ParamInfo, kParamCount> kParams = {{
    {"q_max", "C", &BatteryParams::q_max_c},
    {"C_max", "C", &BatteryParams::C_max_c},
    {"C_b0", "F", &BatteryParams::C_b0_f},
    {"C_b1", "F", &BatteryParams::C_b1_f},
    {"C_b2", "F", &BatteryParams::C_b2_f},
    {"C_b3", "F", &BatteryParams::C_b3_f},
    {"R_s", "ohm", &BatteryParams::R_s_ohm},
    {"C_s", "F", &BatteryParams::C_s_f},
    {"R_cp0", "ohm", &BatteryParams::R_cp0_ohm},
    {"R_cp1", "ohm", &BatteryParams::R_cp1_ohm},
    {"R_cp2", "", &BatteryParams::R_cp2},
    {"C_cp0", "F", &BatteryParams::C_cp0_f},
    {"C_cp1", "F", &BatteryParams::C_cp1_f},
    {"C_cp2", "", &BatteryParams::C_cp2},
    {"R_self", "ohm", &BatteryParams::R_self_ohm},
}};

std::size_t index(Param p) { return static_cast<std::size_t>(p); }

bool is_finite(double x) { return std::isfinite(x); }
template <int N>
bool is_finite(const ceres::Jet<double, N>& x) {
  return std::isfinite(x.a) && x.v.array().isFinite().all();  // the value and every derivative
}

// The optimiser works on x_k = p_k / scale_k, each of order one at the start,
// so that a step in q_max (thousands of coulombs) and one in R_s (tens of
// milliohms) weigh alike and the normal equations are well conditioned.
std::array<double, kParamCount> scales_for(const BatteryParams& start) {
  std::array<double, kParamCount> s{};
  for (std::size_t k = 0; k < kParamCount; ++k) s[k] = std::abs(start.*(kParams[k].field));
  // A parameter that starts at zero borrows the scale of its neighbour.
  auto fallback = [&](Param p, double v) {
    if (!(s[index(p)] > 0)) s[index(p)] = v > 0 ? v : 1.0;
  };
  fallback(Param::kCb2, s[index(Param::kCb1)]);
  fallback(Param::kCb3, s[index(Param::kCb1)]);
  fallback(Param::kCb0, s[index(Param::kCb1)]);
  fallback(Param::kRcp1, s[index(Param::kRcp0)]);
  fallback(Param::kCcp1, s[index(Param::kCcp0)]);
  for (Param p : {Param::kRcp2, Param::kCcp2}) fallback(p, 1.0);
  for (auto& v : s) {
    if (!(v > 0)) v = 1.0;
  }
  return s;
}

constexpr double kChargeScaleC = 10.0;  // of the free initial RC charges

// The blocks of one data set after the 15 shared ones: initial SOC, q_cp, q_cs.
constexpr int kSetBlocks = 3;

// Voltage residuals of one data set: the model simulated along its current.
class SimulationResidual {
 public:
  SimulationResidual(const DataSet& set, const std::array<double, kParamCount>& scales, Integrator integrator)
      : set_(set), scales_(scales), integrator_(integrator) {}

  template <typename T>
  bool operator()(T const* const* x, T* residuals) const {
    FitParams<T> p;
    for (std::size_t k = 0; k < kParamCount; ++k) p.*(kFitFields<T>[k]) = x[k][0] * scales_[k];
    const T& soc0 = x[kParamCount][0];
    equations::State<T> s{p.q_max_c - (1.0 - soc0) * p.C_max_c, x[kParamCount + 1][0] * kChargeScaleC,
                          x[kParamCount + 2][0] * kChargeScaleC};
    const std::size_t n = set_.time_s.size();
    for (std::size_t k = 0; k < n; ++k) {
      if (k > 0) {
        const double dt_s = set_.time_s[k] - set_.time_s[k - 1];
        s = integrator_ == Integrator::kEuler ? equations::euler_step(p, s, set_.current_a[k], dt_s)
                                              : equations::rk4_step(p, s, set_.current_a[k], dt_s);
      }
      const T v = equations::voltage_v(p, s);
      // A trial step that takes the model somewhere unphysical: reject it.
      if (!is_finite(v)) return false;
      residuals[k] = set_.is_held_out(k) ? T(0.0) : v - set_.voltage_v[k];
    }
    return true;
  }

 private:
  const DataSet& set_;
  std::array<double, kParamCount> scales_;
  Integrator integrator_;
};

class ProgressCallback : public ceres::IterationCallback {
 public:
  explicit ProgressCallback(const std::function<void(int, double)>& f) : f_(f) {}
  ceres::CallbackReturnType operator()(const ceres::IterationSummary& s) override {
    f_(s.iteration, s.cost);
    return ceres::SOLVER_CONTINUE;
  }

 private:
  const std::function<void(int, double)>& f_;
};

void check_set(const DataSet& d) {
  const std::string where = d.source.empty() ? d.name : d.source;
  if (d.time_s.size() < 2) throw InputError(where, 0, fmt::format("data set '{}' has {} rows; a fit needs at least 2", d.name, d.time_s.size()));
  if (d.current_a.size() != d.time_s.size() || d.voltage_v.size() != d.time_s.size()) {
    throw InputError(where, 0, fmt::format("data set '{}': {} times, {} currents, {} voltages; they must match",
                                           d.name, d.time_s.size(), d.current_a.size(), d.voltage_v.size()));
  }
  for (std::size_t k = 0; k < d.time_s.size(); ++k) {
    if (!std::isfinite(d.time_s[k]) || !std::isfinite(d.current_a[k]) || !std::isfinite(d.voltage_v[k])) {
      throw InputError(where, 0, fmt::format("data set '{}' row {}: time, current and voltage must be finite", d.name, k + 1));
    }
    // A repeated time is kept: a zero step, the model holds its state and the row's voltage is a residual.
    if (k > 0 && !(d.time_s[k] >= d.time_s[k - 1])) {
      throw InputError(where, 0, fmt::format("data set '{}' row {}: time {} s is before {} s", d.name, k + 1,
                                             d.time_s[k], d.time_s[k - 1]));
    }
  }
  if (!d.held_out.empty() && d.held_out.size() != d.time_s.size()) {
    throw InputError(where, 0, fmt::format("data set '{}': {} held-out flags for {} rows", d.name, d.held_out.size(),
                                           d.time_s.size()));
  }
  if (d.initial_soc && !(*d.initial_soc >= 0 && *d.initial_soc <= 1)) {
    throw InputError(where, 0, fmt::format("data set '{}': initial SOC {} is outside 0..1", d.name, *d.initial_soc));
  }
}

}  // namespace

std::string_view param_name(Param p) { return kParams[index(p)].name; }
std::string_view param_unit(Param p) { return kParams[index(p)].unit; }

std::optional<Param> parse_param(std::string_view name) {
  for (std::size_t k = 0; k < kParamCount; ++k) {
    if (kParams[k].name == name) return static_cast<Param>(k);
  }
  return std::nullopt;
}

double get(const BatteryParams& p, Param which) { return p.*(kParams[index(which)].field); }
void set(BatteryParams& p, Param which, double value) { p.*(kParams[index(which)].field) = value; }

std::vector<Param> all_params() {
  std::vector<Param> v;
  for (std::size_t k = 0; k < kParamCount; ++k) v.push_back(static_cast<Param>(k));
  return v;
}

std::vector<Param> parse_free_list(std::string_view list, std::string_view option) {
  if (list == "all") return all_params();
  std::vector<Param> out;
  std::size_t pos = 0;
  while (pos <= list.size()) {
    const std::size_t comma = std::min(list.find(',', pos), list.size());
    std::string_view name = list.substr(pos, comma - pos);
    while (!name.empty() && name.front() == ' ') name.remove_prefix(1);
    while (!name.empty() && name.back() == ' ') name.remove_suffix(1);
    const auto p = parse_param(name);
    if (!p) {
      std::string names;
      for (const auto& k : kParams) names += (names.empty() ? "" : ", ") + std::string(k.name);
      throw InputError(fmt::format("{}: unknown parameter '{}' (expected all, or a comma-separated list of: {})",
                                   option, excerpt(name), names));
    }
    if (std::find(out.begin(), out.end(), *p) != out.end()) {
      throw InputError(fmt::format("{}: parameter '{}' is listed twice", option, name));
    }
    out.push_back(*p);
    pos = comma + 1;
  }
  return out;
}

BatteryState initial_state(const BatteryParams& p, const DataSet& set) {
  return BatteryModel(p).state_at_soc(set.initial_soc.value_or(1.0));
}

std::vector<double> simulate_voltage(const BatteryParams& p, const std::vector<double>& time_s,
                                     const std::vector<double>& current_a, const BatteryState& x0,
                                     Integrator integrator, BatteryState* final_state) {
  const BatteryModel m(p);
  std::vector<double> v(time_s.size());
  BatteryState x = x0;
  for (std::size_t k = 0; k < time_s.size(); ++k) {
    if (k > 0) x = m.step(x, current_a[k], time_s[k] - time_s[k - 1], integrator);
    v[k] = m.voltage_v(x);
  }
  if (final_state) *final_state = x;
  return v;
}

double rmse_v(const std::vector<double>& modelled_v, const std::vector<double>& measured_v) {
  double sum = 0;
  const std::size_t n = std::min(modelled_v.size(), measured_v.size());
  for (std::size_t k = 0; k < n; ++k) sum += (modelled_v[k] - measured_v[k]) * (modelled_v[k] - measured_v[k]);
  return n > 0 ? std::sqrt(sum / double(n)) : kNaN;
}

std::string series_text(const DataSet& set) {
  std::string out = "time_s,current_a,voltage_v\n";
  for (std::size_t k = 0; k < set.time_s.size(); ++k) {
    out += fmt::format("{},{},{}\n", set.time_s[k], set.current_a[k], set.voltage_v[k]);
  }
  return out;
}

DataSet synthetic_data_set(std::string name, const BatteryParams& truth, const std::vector<double>& time_s,
                           const std::vector<double>& current_a, double initial_soc, double voltage_noise_v,
                           double current_noise_a, unsigned seed) {
  DataSet d;
  d.name = std::move(name);
  d.source = fmt::format("simulated {} (seed {})", d.name, seed);
  d.time_s = time_s;
  d.initial_soc = initial_soc;
  d.voltage_v = simulate_voltage(truth, time_s, current_a, BatteryModel(truth).state_at_soc(initial_soc));
  d.current_a = current_a;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> unit(0.0, 1.0);
  for (std::size_t k = 0; k < time_s.size(); ++k) {
    d.voltage_v[k] += voltage_noise_v * unit(rng);
    d.current_a[k] += current_noise_a * unit(rng);
  }
  return d;
}

std::vector<std::string> region_problems(const BatteryParams& p) {
  std::vector<std::string> problems;
  if (!(p.q_max_c >= p.C_max_c)) {
    problems.push_back(fmt::format("q_max {} C is below C_max {} C: the charge would go negative before SOC 0",
                                   p.q_max_c, p.C_max_c));
  }
  if (!(p.R_s_ohm * p.C_s_f > 0)) problems.push_back(fmt::format("R_s C_s = {} s: must be positive", p.R_s_ohm * p.C_s_f));
  const BatteryModel m(p);
  bool cb = false, ccp = false, rcp = false, ocv = false;
  for (int j = 0; j < detail::kFineGrid; ++j) {
    const double soc = j / double(detail::kFineGrid - 1);
    if (!cb && !(m.C_b(soc) > 0)) {
      problems.push_back(fmt::format("C_b at SOC {:.3f} is {:.6g} F: must be positive", soc, m.C_b(soc)));
      cb = true;
    }
    if (!ccp && !(m.C_cp(soc) > 0)) {
      problems.push_back(fmt::format("C_cp at SOC {:.3f} is {:.6g} F: must be positive", soc, m.C_cp(soc)));
      ccp = true;
    }
    if (!rcp && !(m.R_cp(soc) > 0)) {
      problems.push_back(fmt::format("R_cp at SOC {:.3f} is {:.6g} ohm: must be positive", soc, m.R_cp(soc)));
      rcp = true;
    }
    if (!cb && !ocv && !(detail::ocv_slope_times_cb2(p, soc) > detail::kSlopeMargin * p.C_max_c * m.C_b(soc))) {
      problems.push_back(fmt::format("the open-circuit voltage does not rise with SOC (by 0.1 %) at SOC {:.3f} "
                                     "(q_max {:.6g} C, "
                                     "C_max {:.6g} C, C_b {:.6g} F there)",
                                     soc, p.q_max_c, p.C_max_c, m.C_b(soc)));
      ocv = true;
    }
  }
  return problems;
}

namespace {

// The least-squares problem of one solve: the scaled parameters, each data
// set's initial state, their residual blocks and bounds. Built in place (the
// blocks point into it), never copied.
class FitProblem {
 public:
  FitProblem(const std::vector<DataSet>& sets, const BatteryParams& start, const FitOptions& options, bool walls);
  FitProblem(const FitProblem&) = delete;
  FitProblem& operator=(const FitProblem&) = delete;

  BatteryParams params() const {
    BatteryParams p = start;
    for (std::size_t k = 0; k < kParamCount; ++k) p.*(kParams[k].field) = x[k] * scales[k];
    return p;
  }
  // The RMSE over the rows fitted; each set's figures into `per_set` when given.
  double rmse(const BatteryParams& p, std::vector<SetResult>* per_set) const;

  const std::vector<DataSet>& sets;
  const BatteryParams& start;
  const FitOptions& options;
  std::array<double, kParamCount> scales{};
  std::array<double, kParamCount> x{};
  // Per set: initial SOC, q_cp / kChargeScaleC, q_cs / kChargeScaleC.
  std::vector<std::array<double, kSetBlocks>> set_x;
  std::vector<bool> soc_free, rc_free;
  std::size_t rows = 0;
  ceres::Problem problem;
  std::vector<ceres::ResidualBlockId> set_blocks;

 private:
  bool is_free(Param p) const {
    return std::find(options.free.begin(), options.free.end(), p) != options.free.end();
  }
  void add_residuals(bool walls);
  void bound_parameters();
  BatteryState state_of(const BatteryParams& p, std::size_t d) const {
    BatteryState s = BatteryModel(p).state_at_soc(set_x[d][0]);
    s.q_cp_c() = set_x[d][1] * kChargeScaleC;
    s.q_cs_c() = set_x[d][2] * kChargeScaleC;
    return s;
  }
};

void check_inputs(const std::vector<DataSet>& sets, const BatteryParams& start) {
  if (sets.empty()) throw InputError("the fit needs at least one data set");
  for (const auto& d : sets) check_set(d);
  if (const auto problems = check_params(start); !problems.empty()) {
    std::string all;
    for (const auto& p : problems) all += "\n  " + p;
    throw InputError(fmt::format("the start parameters are not physical:{}", all));
  }
}

FitProblem::FitProblem(const std::vector<DataSet>& sets_in, const BatteryParams& start_in, const FitOptions& options_in,
                       bool walls)
    : sets(sets_in), start(start_in), options(options_in), scales(scales_for(start_in)), set_x(sets_in.size()) {
  for (std::size_t k = 0; k < kParamCount; ++k) x[k] = start.*(kParams[k].field) / scales[k];
  for (std::size_t d = 0; d < sets.size(); ++d) {
    set_x[d] = {sets[d].initial_soc.value_or(sets[d].initial_soc_start.value_or(1.0)), 0.0, 0.0};
    for (std::size_t k = 0; k < sets[d].time_s.size(); ++k) rows += sets[d].is_held_out(k) ? 0 : 1;
  }
  if (rows == 0) throw InputError("every row of every data set is held out: the fit has nothing to fit");
  for (std::size_t k = 0; k < kParamCount; ++k) problem.AddParameterBlock(&x[k], 1);
  for (auto& sx : set_x) {
    for (auto& v : sx) problem.AddParameterBlock(&v, 1);
  }
  add_residuals(walls);
  bound_parameters();
}

void FitProblem::add_residuals(bool walls) {
  constexpr int kStride = 8;  // Jet width: the per-pack fit's two parameters in one pass, a full fit in two
  for (std::size_t d = 0; d < sets.size(); ++d) {
    auto* cost = new ceres::DynamicAutoDiffCostFunction<SimulationResidual, kStride>(
        new SimulationResidual(sets[d], scales, options.integrator));
    std::vector<double*> blocks;
    for (std::size_t k = 0; k < kParamCount; ++k) {
      cost->AddParameterBlock(1);
      blocks.push_back(&x[k]);
    }
    for (auto& v : set_x[d]) {
      cost->AddParameterBlock(1);
      blocks.push_back(&v);
    }
    cost->SetNumResiduals(static_cast<int>(sets[d].time_s.size()));
    set_blocks.push_back(problem.AddResidualBlock(cost, nullptr, blocks));
  }
  double max_dt_s = 0;
  for (const auto& d : sets) {
    for (std::size_t k = 1; k < d.time_s.size(); ++k) max_dt_s = std::max(max_dt_s, d.time_s[k] - d.time_s[k - 1]);
  }
  // Strong enough that a 1 % violation outweighs a 10 mV misfit on every row.
  const double weight = 1.0 * std::sqrt(double(rows));
  auto* cost = new ceres::DynamicAutoDiffCostFunction<ConstraintPenalty, kStride>(
      new ConstraintPenalty(start, scales, weight, max_dt_s, walls));
  std::vector<double*> blocks;
  for (std::size_t k = 0; k < kParamCount; ++k) {
    cost->AddParameterBlock(1);
    blocks.push_back(&x[k]);
  }
  cost->SetNumResiduals(ConstraintPenalty::kResiduals);
  problem.AddResidualBlock(cost, nullptr, blocks);
}

// Bounds on single parameters (README.md, "Bounds"), and which of each set's
// initial state is free.
void FitProblem::bound_parameters() {
  for (std::size_t k = 0; k < kParamCount; ++k) {
    const auto p = static_cast<Param>(k);
    if (!is_free(p)) {
      problem.SetParameterBlockConstant(&x[k]);
      continue;
    }
    const double s = scales[k];
    switch (p) {
      case Param::kQMax: case Param::kCMax: case Param::kRs: case Param::kCs: case Param::kRcp0: case Param::kCcp0:
      case Param::kRself:
        // Positive, and within a factor 1000 of the start either way.
        problem.SetParameterLowerBound(&x[k], 0, 1e-3 * std::abs(x[k]));
        problem.SetParameterUpperBound(&x[k], 0, 1e3 * std::abs(x[k]));
        break;
      case Param::kRcp1: case Param::kCcp1:
        if (get(start, p) >= 0) problem.SetParameterLowerBound(&x[k], 0, 0.0);
        break;
      case Param::kRcp2: case Param::kCcp2:
        problem.SetParameterLowerBound(&x[k], 0, -100.0 / s);
        problem.SetParameterUpperBound(&x[k], 0, 100.0 / s);
        break;
      default:
        break;  // C_b0..C_b3: any sign; C_b > 0 over SOC 0..1 is the penalty's
    }
  }
  soc_free.resize(sets.size());
  rc_free.resize(sets.size());
  for (std::size_t d = 0; d < sets.size(); ++d) {
    soc_free[d] = !sets[d].initial_soc.has_value();
    rc_free[d] = !sets[d].rest_at_start;
    if (soc_free[d]) {
      problem.SetParameterLowerBound(&set_x[d][0], 0, 0.0);
      problem.SetParameterUpperBound(&set_x[d][0], 0, 1.0);
    } else {
      problem.SetParameterBlockConstant(&set_x[d][0]);
    }
    if (!rc_free[d]) {
      problem.SetParameterBlockConstant(&set_x[d][1]);
      problem.SetParameterBlockConstant(&set_x[d][2]);
    }
  }
}

double FitProblem::rmse(const BatteryParams& p, std::vector<SetResult>* per_set) const {
  double sum = 0;
  for (std::size_t d = 0; d < sets.size(); ++d) {
    const auto v = simulate_voltage(p, sets[d].time_s, sets[d].current_a, state_of(p, d), options.integrator);
    double seen = 0, held = 0;
    std::size_t n_seen = 0, n_held = 0;
    for (std::size_t k = 0; k < v.size(); ++k) {
      const double e = v[k] - sets[d].voltage_v[k];
      if (sets[d].is_held_out(k)) {
        held += e * e;
        ++n_held;
      } else {
        seen += e * e;
        ++n_seen;
      }
    }
    sum += seen;
    if (per_set) {
      SetResult s;
      s.name = sets[d].name;
      s.initial_soc = set_x[d][0];
      s.initial_soc_free = soc_free[d];
      s.rmse_v = n_seen ? std::sqrt(seen / double(n_seen)) : kNaN;
      s.held_out_rmse_v = n_held ? std::sqrt(held / double(n_held)) : kNaN;
      s.fitted_rows = n_seen;
      s.held_out_rows = n_held;
      s.modelled_v = v;
      per_set->push_back(std::move(s));
    }
  }
  return std::sqrt(sum / double(rows));
}

// Levenberg-Marquardt from the start; the solver's account into `result`.
ceres::Solver::Summary solve(FitProblem& f, FitResult& result) {
  ceres::Solver::Options so;
  so.minimizer_type = ceres::TRUST_REGION;
  so.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  so.linear_solver_type = ceres::DENSE_QR;
  so.max_num_iterations = f.options.max_iterations;
  so.function_tolerance = 1e-10;
  so.gradient_tolerance = 1e-12;
  so.parameter_tolerance = 1e-10;
  so.num_threads = 1;
  so.logging_type = ceres::SILENT;
  std::unique_ptr<ProgressCallback> callback;
  if (f.options.progress) {
    callback = std::make_unique<ProgressCallback>(f.options.progress);
    so.callbacks.push_back(callback.get());
  }
  ceres::Solver::Summary summary;
  ceres::Solve(so, &f.problem, &summary);
  result.solver.name = fmt::format("Ceres Solver {}, Levenberg-Marquardt, automatic derivatives", CERES_VERSION_STRING);
  result.solver.iterations = static_cast<int>(summary.iterations.size()) - 1;
  result.solver.termination = ceres::TerminationTypeToString(summary.termination_type);
  result.solver.usable = summary.IsSolutionUsable();
  result.solver.initial_cost = summary.initial_cost;
  result.solver.final_cost = summary.final_cost;
  result.solver.time_s = summary.total_time_in_seconds;
  result.solver.brief = summary.BriefReport();
  return summary;
}

// The free blocks at the optimum, with a name and the scale of each: the
// model's free parameters, then each set's free initial state.
struct FreeBlocks {
  std::vector<const double*> blocks;
  std::vector<std::string> names;
  std::vector<double> scales;
};

FreeBlocks free_blocks_of(FitProblem& f) {
  FreeBlocks out;
  for (Param p : f.options.free) {
    out.blocks.push_back(&f.x[index(p)]);
    out.names.emplace_back(param_name(p));
    out.scales.push_back(f.scales[index(p)]);
  }
  for (std::size_t d = 0; d < f.sets.size(); ++d) {
    if (f.soc_free[d]) {
      out.blocks.push_back(&f.set_x[d][0]);
      out.names.push_back(fmt::format("initial SOC of {}", f.sets[d].name));
      out.scales.push_back(1.0);
    }
    if (f.rc_free[d]) {
      for (int j = 1; j <= 2; ++j) {
        out.blocks.push_back(&f.set_x[d][j]);
        out.names.push_back(fmt::format("initial {} of {}", j == 1 ? "q_cp" : "q_cs", f.sets[d].name));
        out.scales.push_back(kChargeScaleC);
      }
    }
  }
  return out;
}

// Each free parameter's uncertainty and whether the data identify it; each
// set's initial SOC's.
void add_uncertainty(FitProblem& f, const ceres::Solver::Summary& summary, FitResult& result) {
  const FitOptions& options = f.options;
  const FreeBlocks free = free_blocks_of(f);
  const std::size_t m = free.blocks.size();
  const double dof = double(f.rows) - double(m);
  result.residual_sigma_v = dof > 0 ? std::sqrt(2.0 * summary.final_cost / dof) : kNaN;
  const detail::BlockCovariance c =
      detail::block_covariance(f.problem, free.blocks, free.scales, result.residual_sigma_v * result.residual_sigma_v);
  result.covariance_rank_deficient = c.rank_deficient;
  const detail::HacCovariance hac = detail::hac_scaled(f.problem, f.set_blocks, free.blocks, f.sets, free.scales);
  result.hac_lag = hac.lag;
  result.residual_lag1_autocorrelation = hac.rho;
  const Eigen::MatrixXd& cov_hac = hac.cov;
  auto sigma_of = [&](std::size_t i) {
    return c.in_null_space[i] ? kNaN : std::sqrt(std::max(0.0, c.cov(long(i), long(i))));
  };
  auto sigma_hac_of = [&](std::size_t i) {
    return c.in_null_space[i] ? kNaN : std::sqrt(std::max(0.0, cov_hac(long(i), long(i))));
  };
  for (std::size_t i = 0; i < options.free.size(); ++i) {
    const Param p = options.free[i];
    ParamResult r;
    r.param = p;
    r.start = get(f.start, p);
    r.fitted = get(result.fitted, p);
    r.sigma = sigma_of(i);
    r.sigma_hac = sigma_hac_of(i);
    r.null_component = c.null_component[i];
    r.relative_sigma = r.sigma / std::abs(r.fitted);
    std::vector<std::string> why;
    if (c.in_null_space[i]) why.emplace_back("the covariance is rank-deficient in its direction");
    if (!c.in_null_space[i] && !std::isfinite(r.sigma)) why.emplace_back("no covariance at the optimum");
    if (std::isfinite(r.sigma) && !(r.sigma <= options.max_relative_sigma * std::abs(r.fitted))) {
      why.push_back(fmt::format("1-sigma is {:.0f} % of its value (limit {:.0f} %)",
                                100 * r.sigma / std::abs(r.fitted), 100 * options.max_relative_sigma));
    }
    // A pseudo-inverse's correlations along a null space say nothing: only
    // those among the parameters the data do determine are reported.
    for (std::size_t j = 0; j < m && !c.in_null_space[i]; ++j) {
      if (j == i || c.in_null_space[j] || !std::isfinite(c.cov(long(i), long(j)))) continue;
      const double denom = std::sqrt(c.cov(long(i), long(i)) * c.cov(long(j), long(j)));
      if (!(denom > 0)) continue;
      const double corr = c.cov(long(i), long(j)) / denom;
      if (std::abs(corr) > options.max_abs_correlation) {
        why.push_back(fmt::format("correlation {:+.4f} with {}", corr, free.names[j]));
      }
    }
    r.identifiable = why.empty();
    for (std::size_t k = 0; k < why.size(); ++k) r.why += (k ? "; " : "") + why[k];
    result.params.push_back(r);
  }
  std::size_t i = options.free.size();
  for (std::size_t d = 0; d < f.sets.size(); ++d) {
    if (f.soc_free[d]) {
      result.sets[d].initial_soc_sigma = sigma_of(i);
      result.sets[d].initial_soc_sigma_hac = sigma_hac_of(i++);
    }
    if (f.rc_free[d]) i += 2;
  }
}

// One solve; `walls`: trial steps outside the region are rejected (region.h).
FitResult fit_with(const std::vector<DataSet>& sets, const BatteryParams& start, const FitOptions& options,
                   bool walls) {
  check_inputs(sets, start);
  FitProblem f(sets, start, options, walls);
  FitResult result;
  result.start = start;
  result.start_rmse_v = f.rmse(start, nullptr);
  const ceres::Solver::Summary summary = solve(f, result);
  result.fitted = f.params();
  result.rmse_v = f.rmse(result.fitted, &result.sets);
  result.problems = check_params(result.fitted);
  for (auto& p : region_problems(result.fitted)) result.problems.push_back(std::move(p));
  add_uncertainty(f, summary, result);
  return result;
}

}  // namespace

// The penalties alone first: they let Levenberg-Marquardt cut corners
// through a narrow region (q_max - C_max is a sliver of q_max) and usually end
// inside. When the result is outside and the start inside, solve again from
// the start with the walls, which cannot end outside.
FitResult fit(const std::vector<DataSet>& sets, const BatteryParams& start, const FitOptions& options) {
  FitResult r = fit_with(sets, start, options, false);
  if (r.problems.empty() || options.max_iterations == 0 || !detail::inside_region(start)) return r;
  return fit_with(sets, start, options, true);
}

}  // namespace hilstand::fit
