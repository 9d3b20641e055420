#include "model/validity.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>

#include "common/error.h"

namespace hilstand {
namespace {

constexpr int kGrid = 1000;  // SOC steps of 1/1000
// The discharge simulation's step count is bounded; a smaller current than
// the one this allows is closer to the open-circuit curve, checked on its own.
constexpr double kMaxSteps = 2e6;

double grid_soc(int i) { return static_cast<double>(i) / kGrid; }

// dC_b/dSOC (Eq. 1 differentiated).
double C_b_slope(const BatteryParams& p, double soc) {
  return p.C_b1_f + soc * (2.0 * p.C_b2_f + soc * 3.0 * p.C_b3_f);
}

struct Field {
  std::string_view key;
  double BatteryParams::*field;
};
constexpr Field kFields[] = {
    {"q_max", &BatteryParams::q_max_c},   {"C_max", &BatteryParams::C_max_c}, {"C_b0", &BatteryParams::C_b0_f},
    {"C_b1", &BatteryParams::C_b1_f},     {"C_b2", &BatteryParams::C_b2_f},   {"C_b3", &BatteryParams::C_b3_f},
    {"R_s", &BatteryParams::R_s_ohm},     {"C_s", &BatteryParams::C_s_f},     {"R_cp0", &BatteryParams::R_cp0_ohm},
    {"R_cp1", &BatteryParams::R_cp1_ohm}, {"R_cp2", &BatteryParams::R_cp2},   {"C_cp0", &BatteryParams::C_cp0_f},
    {"C_cp1", &BatteryParams::C_cp1_f},   {"C_cp2", &BatteryParams::C_cp2},   {"R_self", &BatteryParams::R_self_ohm},
};

class Checker {
 public:
  Checker(const BatteryParams& p, const ValidityOptions& options) : p_(p), model_(p), options_(options) {}

  ValidityReport run() {
    if (!check_finite()) return std::move(report_);
    if (!(p_.C_max_c > 0)) {
      add(ValidityKind::kCapacityNotPositive, "C_max", std::nullopt,
          fmt::format("C_max is {} C; the usable capacity must be positive (SOC runs from q_max down to "
                      "q_max - C_max)",
                      p_.C_max_c));
      return finish();
    }
    check_scalars();
    const bool cb_ok = check_grid("C_b0..C_b3", ValidityKind::kBulkCapacitanceNotPositive, "C_b", "F",
                                  [&](double s) { return model_.C_b(s); });
    check_grid("R_cp0..R_cp2", ValidityKind::kTimeConstantNotPositive, "R_cp", "ohm",
               [&](double s) { return model_.R_cp(s); });
    check_grid("C_cp0..C_cp2", ValidityKind::kTimeConstantNotPositive, "C_cp", "F",
               [&](double s) { return model_.C_cp(s); });
    if (cb_ok) {
      const bool ocv_positive = check_ocv_positive();
      if (ocv_positive) check_ocv_increasing();
    }
    // The discharge needs a model whose derivative is defined everywhere.
    if (report_.problems.empty() || only_soc_dependent_ocv_problems()) check_discharge();
    return finish();
  }

 private:
  void add(ValidityKind kind, std::string parameter, std::optional<double> soc, std::string detail) {
    report_.problems.push_back({kind, std::move(parameter), soc, std::move(detail)});
  }

  // Records that the SOC-dependent conditions hold only above `soc`.
  void valid_above(double soc) { valid_from_ = std::max(valid_from_, soc); }

  bool check_finite() {
    bool ok = true;
    for (const auto& f : kFields) {
      const double v = p_.*(f.field);
      if (!std::isfinite(v)) {
        add(ValidityKind::kNotFinite, std::string(f.key), std::nullopt,
            fmt::format("{} is {}; every parameter must be a finite number", f.key, v));
        ok = false;
      }
    }
    if (!ok) whole_range_bad_ = true;
    return ok;
  }

  void check_scalars() {
    if (!(p_.R_s_ohm > 0)) {
      add(ValidityKind::kTimeConstantNotPositive, "R_s", std::nullopt,
          fmt::format("R_s is {} ohm, so the time constant R_s*C_s is not positive; R_s must be positive",
                      p_.R_s_ohm));
      whole_range_bad_ = true;
    }
    if (!(p_.C_s_f > 0)) {
      add(ValidityKind::kTimeConstantNotPositive, "C_s", std::nullopt,
          fmt::format("C_s is {} F, so the time constant R_s*C_s is not positive; C_s must be positive", p_.C_s_f));
      whole_range_bad_ = true;
    }
    if (!(p_.R_self_ohm > 0)) {
      add(ValidityKind::kSelfDischargeNotPositive, "R_self", std::nullopt,
          fmt::format("R_self is {} ohm; the self-discharge resistance must be positive (a large value, e.g. "
                      "1e4 ohm, for little self-discharge)",
                      p_.R_self_ohm));
      whole_range_bad_ = true;
    }
  }

  // `value(soc)` > 0 on the grid; the first failure from SOC 1 down bounds
  // the valid range.
  template <typename F>
  bool check_grid(std::string parameter, ValidityKind kind, std::string_view symbol, std::string_view unit,
                  const F& value) {
    for (int i = kGrid; i >= 0; --i) {
      const double s = grid_soc(i);
      const double v = value(s);
      if (!(v > 0)) {
        const std::string consequence =
            kind == ValidityKind::kBulkCapacitanceNotPositive ? "" : " (the time constant R_cp*C_cp is not positive)";
        add(kind, std::move(parameter), s,
            fmt::format("{} at SOC {:.3f} is {:.4g} {}{}; it must be positive over SOC 0..1", symbol, s, v, unit,
                        consequence));
        valid_above(i == kGrid ? 2.0 : grid_soc(i + 1));
        return false;
      }
    }
    return true;
  }

  bool check_ocv_positive() {
    const double q0 = p_.q_max_c - p_.C_max_c;
    if (q0 > 0) return true;
    // q_b rises linearly with SOC and C_b > 0, so the OCV is positive above
    // the SOC where q_b crosses zero.
    const double s_zero = -q0 / p_.C_max_c;
    add(ValidityKind::kOcvNotPositive, "q_max", std::min(s_zero, 1.0),
        fmt::format("q_max - C_max = {:.4g} C, so the charge q_b and the open-circuit voltage are not positive "
                    "below SOC {:.3f}; q_max must exceed C_max ({} C){}",
                    q0, std::min(s_zero, 1.0), p_.C_max_c, bounds_hint()));
    valid_above(s_zero >= 1 ? 2.0 : s_zero + 1.0 / kGrid);
    return false;
  }

  // dOCV/dSOC has the sign of C_max*C_b - q_b*C_b' (OCV = q_b / C_b).
  void check_ocv_increasing() {
    for (int i = kGrid; i >= 0; --i) {
      const double s = grid_soc(i);
      const double q_b = p_.q_max_c - (1.0 - s) * p_.C_max_c;
      const double slope = p_.C_max_c * model_.C_b(s) - q_b * C_b_slope(p_, s);
      if (!(slope > 0)) {
        // Name the SOC below the failure where the open-circuit voltage is highest.
        double worst = 0;
        for (int k = 0; k <= i; ++k) {
          if (model_.open_circuit_voltage_v(grid_soc(k)) > model_.open_circuit_voltage_v(worst)) worst = grid_soc(k);
        }
        add(ValidityKind::kOcvNotIncreasing, "q_max", s,
            fmt::format("C_b at SOC {:.2f} is {:.3g} F but q_max - C_max = {:.3g} C: the open-circuit voltage rises "
                        "below SOC {:.2f} ({:.2f} V there, {:.2f} V at SOC {:.2f}){}",
                        worst, model_.C_b(worst), p_.q_max_c - p_.C_max_c, s, model_.open_circuit_voltage_v(s),
                        model_.open_circuit_voltage_v(worst), worst, bounds_hint()));
        valid_above(i == kGrid ? 2.0 : grid_soc(i + 1));
        return;
      }
    }
  }

  std::string bounds_hint() const {
    const auto b = q_max_bounds(p_);
    if (!b) return "";
    if (!std::isfinite(b->upper_c)) return fmt::format("; with this C_b, q_max must exceed {:.6g} C", b->lower_c);
    if (!(b->upper_c > b->lower_c)) {
      return "; no q_max makes this C_b's open-circuit voltage increase over SOC 0..1: change C_b0..C_b3";
    }
    return fmt::format("; with this C_b and C_max, q_max must lie within {:.6g}..{:.6g} C", b->lower_c, b->upper_c);
  }

  bool only_soc_dependent_ocv_problems() const {
    return std::all_of(report_.problems.begin(), report_.problems.end(), [](const ValidityProblem& q) {
      return q.kind == ValidityKind::kOcvNotIncreasing || q.kind == ValidityKind::kOcvNotPositive;
    });
  }

  // A constant-current discharge from full at rest down to SOC 0, RK4 with a
  // step well inside the fastest time constant.
  void check_discharge() {
    double current_a = options_.discharge_current_a.value_or(p_.C_max_c / 3600.0);
    if (!(current_a > 0) || !std::isfinite(current_a)) current_a = p_.C_max_c / 3600.0;
    double tau_s = p_.R_s_ohm * p_.C_s_f;
    for (int i = 0; i <= kGrid; ++i) tau_s = std::min(tau_s, model_.R_cp(grid_soc(i)) * model_.C_cp(grid_soc(i)));
    const double dt_s = std::min(tau_s / 4.0, 1.0);
    current_a = std::max(current_a, p_.C_max_c / (kMaxSteps * dt_s));
    report_.discharge_current_a = current_a;
    BatteryState x = model_.full_state();
    double v_min = model_.voltage_v(x), soc_at_min = 1.0;
    const double tolerance_v = 1e-7;
    for (double steps = 0; steps < kMaxSteps * 1.1 && model_.soc(x) > 0; ++steps) {
      x = model_.step(x, current_a, dt_s, Integrator::kRk4);
      const double v = model_.voltage_v(x);
      const double s = model_.soc(x);
      if (!std::isfinite(v)) break;
      if (v <= v_min) {
        v_min = v;
        soc_at_min = s;
      } else if (v > v_min + tolerance_v) {
        // Follow the rise down to SOC 0, to say how far it goes.
        double v_end = v, soc_end = s;
        while (model_.soc(x) > 0 && std::isfinite(model_.voltage_v(x))) {
          x = model_.step(x, current_a, dt_s, Integrator::kRk4);
          if (std::isfinite(model_.voltage_v(x))) {
            v_end = model_.voltage_v(x);
            soc_end = std::max(model_.soc(x), 0.0);
          }
        }
        const bool ocv_cause = report_.has(ValidityKind::kOcvNotIncreasing);
        add(ValidityKind::kVoltageRisesInDischarge, ocv_cause ? "q_max" : "R_cp0..R_cp2, C_cp0..C_cp2", soc_at_min,
            fmt::format("under a constant {:.4g} A discharge from full the terminal voltage falls to {:.2f} V at "
                        "SOC {:.2f}, then rises, to {:.2f} V at SOC {:.2f}; it must not rise while discharging{}",
                        current_a, v_min, soc_at_min, v_end, soc_end,
                        ocv_cause ? " (the open-circuit voltage above)" : ""));
        valid_above(soc_at_min);
        return;
      }
    }
  }

  ValidityReport finish() {
    if (!whole_range_bad_ && valid_from_ <= 1.0) report_.valid_range = SocRange{valid_from_, 1.0};
    return std::move(report_);
  }

  const BatteryParams& p_;
  BatteryModel model_;
  ValidityOptions options_;
  ValidityReport report_;
  double valid_from_ = 0;
  bool whole_range_bad_ = false;
};

}  // namespace

std::string_view to_string(ValidityKind kind) {
  switch (kind) {
    case ValidityKind::kNotFinite: return "parameter not finite";
    case ValidityKind::kCapacityNotPositive: return "capacity not positive";
    case ValidityKind::kBulkCapacitanceNotPositive: return "bulk capacitance not positive";
    case ValidityKind::kOcvNotPositive: return "open-circuit voltage not positive";
    case ValidityKind::kOcvNotIncreasing: return "open-circuit voltage not increasing with SOC";
    case ValidityKind::kVoltageRisesInDischarge: return "voltage rises in discharge";
    case ValidityKind::kTimeConstantNotPositive: return "time constant not positive";
    case ValidityKind::kSelfDischargeNotPositive: return "self-discharge resistance not positive";
  }
  return "unknown";
}

bool ValidityReport::has(ValidityKind kind) const {
  return std::any_of(problems.begin(), problems.end(), [&](const ValidityProblem& p) { return p.kind == kind; });
}

std::string ValidityReport::message(const std::string& file, std::string_view what) const {
  std::string out;
  for (const auto& p : problems) {
    if (!out.empty()) out += "\n";
    if (!file.empty()) out += file + ": ";
    if (!what.empty()) out += fmt::format("{}: ", what);
    out += p.text();
  }
  return out;
}

std::string ValidityProblem::text() const { return fmt::format("not a physical battery ({}): {}", parameter, detail); }

ValidityReport check_validity(const BatteryParams& p, const ValidityOptions& options) {
  return Checker(p, options).run();
}

void require_valid(const BatteryParams& p, const std::string& file, const ValidityOptions& options,
                   std::string_view what) {
  const ValidityReport report = check_validity(p, options);
  if (report.ok()) return;
  // Every line names the file; InputError adds it to the first.
  std::string text = report.message(file, what);
  if (!file.empty()) text.erase(0, file.size() + 2);
  throw InputError(file, 0, text);
}

std::optional<QMaxBounds> q_max_bounds(const BatteryParams& p) {
  if (!(p.C_max_c > 0)) return std::nullopt;
  const BatteryModel model(p);
  double upper = std::numeric_limits<double>::infinity();
  for (int i = 0; i <= kGrid; ++i) {
    const double s = grid_soc(i);
    const double C_b = model.C_b(s);
    if (!(C_b > 0)) return std::nullopt;
    const double slope = C_b_slope(p, s);
    if (slope > 0) upper = std::min(upper, (1.0 - s) * p.C_max_c + p.C_max_c * C_b / slope);
  }
  return QMaxBounds{p.C_max_c, upper};
}

std::optional<double> largest_discharge_current_a(const std::vector<double>& current_a) {
  std::optional<double> largest;
  for (double i : current_a) {
    if (std::isfinite(i) && i > 0 && (!largest || i > *largest)) largest = i;
  }
  return largest;
}

std::optional<double> largest_discharge_current_a(const LoadProfile& profile, const BatteryParams& p) {
  const std::optional<double> largest = largest_discharge_current_a(profile.value);
  if (!largest || profile.kind == LoadProfile::Kind::kCurrent) return largest;
  const BatteryModel model(p);
  double v_min = std::numeric_limits<double>::infinity();
  for (int i = kGrid / 10; i <= kGrid; ++i) v_min = std::min(v_min, model.open_circuit_voltage_v(grid_soc(i)));
  if (!(v_min > 0) || !std::isfinite(v_min)) return std::nullopt;
  return *largest / v_min;
}

}  // namespace hilstand
