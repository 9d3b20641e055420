#include "datacheck/data_check.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <limits>
#include <string_view>

#include "common/error.h"
#include "data/header.h"

namespace hilstand::datacheck {
namespace {

using data::Dimension;
using data::Role;

// The pack's figures every check reads: the open-circuit range over SOC 0..1,
// the largest steady resistance (R_s + R_cp) and the usable capacity.
struct Pack {
  BatteryModel model;
  double ocv_lo_v = 0, ocv_hi_v = 0;
  double r_max_ohm = 0;
  double capacity_c = 0;
  double limit_a = 0;
};

Pack pack_of(const BatteryParams& p) {
  Pack k{BatteryModel(p)};
  k.ocv_lo_v = std::numeric_limits<double>::infinity();
  k.ocv_hi_v = -k.ocv_lo_v;
  for (int i = 0; i <= 100; ++i) {
    const double soc = i / 100.0;
    const double v = k.model.open_circuit_voltage_v(soc);
    k.ocv_lo_v = std::min(k.ocv_lo_v, v);
    k.ocv_hi_v = std::max(k.ocv_hi_v, v);
    k.r_max_ohm = std::max(k.r_max_ohm, p.R_s_ohm + k.model.R_cp(soc));
  }
  k.capacity_c = p.C_max_c;
  k.limit_a = kCurrentLimitC * p.C_max_c / 3600.0;
  return k;
}

// The SOC whose open-circuit voltage is nearest `v` (0..1, on a grid of 0.005).
double soc_from_ocv(const Pack& k, double v) {
  double best = 0, best_err = std::numeric_limits<double>::infinity();
  for (int i = 0; i <= 200; ++i) {
    const double soc = i / 200.0;
    const double err = std::abs(k.model.open_circuit_voltage_v(soc) - v);
    if (err < best_err) {
      best_err = err;
      best = soc;
    }
  }
  return best;
}

double median(std::vector<double> v) {
  if (v.empty()) return std::nan("");
  const auto mid = v.begin() + static_cast<long>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

double median_step_s(const std::vector<double>& t) {
  std::vector<double> steps;
  for (std::size_t k = 1; k < t.size(); ++k) steps.push_back(t[k] - t[k - 1]);
  return median(std::move(steps));
}

// The units a fix may propose, per dimension: names the reader knows (header.cc).
std::vector<std::string_view> units_for(Dimension d) {
  switch (d) {
    case Dimension::kTime: return {"s", "ms", "min", "h"};
    case Dimension::kCurrent: return {"A", "mA"};
    case Dimension::kVoltage: return {"V", "mV"};
    case Dimension::kPower: return {"W", "mW", "kW"};
  }
  return {};
}

const data::ColumnRead* column_of(const data::Recording& r, Role role, int pack = 0) {
  for (const auto& c : r.columns) {
    if (c.role == role && (role != Role::kPackVoltage || c.pack == pack)) return &c;
  }
  return nullptr;
}

std::string quoted(const std::string& arg) {
  const bool plain = std::all_of(arg.begin(), arg.end(), [](char c) {
    return std::isalnum(static_cast<unsigned char>(c)) || std::string_view("_-.,=:/()[]").find(c) != std::string_view::npos;
  });
  return plain ? arg : "\"" + arg + "\"";
}

Fix unit_fix(const data::ColumnRead& c, std::string_view unit) {
  Fix f;
  f.what = Fix::What::kUnit;
  f.role = c.role;
  f.pack = c.pack;
  f.column = c.column;
  f.unit = std::string(unit);
  f.option = "--columns " + quoted(fmt::format("{}={}:{}", data::role_label(c.role, c.pack), c.column, unit));
  return f;
}

// A unit of the column's dimension other than the one read, with the factor it
// would multiply the values by.
struct Candidate {
  const data::ColumnRead* column = nullptr;
  std::string_view unit;
  double factor = 1;
};

std::vector<Candidate> candidates(const data::ColumnRead* c) {
  std::vector<Candidate> out;
  if (c == nullptr) return out;
  const Dimension d = data::dimension_of(c->role);
  for (auto u : units_for(d)) {
    const double f = *data::unit_scale(u, d) / c->scale;
    if (std::abs(std::log10(f)) > 0.01) out.push_back({c, u, f});
  }
  return out;
}

// A voltage series the command uses, with the column it came from.
struct VoltageSeries {
  const std::vector<double>* v = nullptr;
  const data::ColumnRead* column = nullptr;
  std::string label;
};

std::vector<VoltageSeries> voltages_used(const data::Recording& r, Use use) {
  std::vector<VoltageSeries> out;
  auto packs = [&] {
    for (std::size_t k = 0; k < r.pack_voltage_v.size(); ++k) {
      const int pack = static_cast<int>(k + 1);
      out.push_back({&r.pack_voltage_v[k], column_of(r, Role::kPackVoltage, pack), fmt::format("pack {} voltage", pack)});
    }
  };
  if (use == Use::kPackVoltages && !r.pack_voltage_v.empty()) {
    packs();
  } else if (!r.voltage_v.empty()) {
    out.push_back({&r.voltage_v, column_of(r, Role::kVoltage), "voltage"});
  } else {
    packs();
  }
  return out;
}

// The current the command uses: the file's, or power over voltage (over the
// pack's lowest open-circuit voltage for a profile of power alone: the
// largest current that power could mean).
struct CurrentSeries {
  std::vector<double> i_a;
  const data::ColumnRead* column = nullptr;
  std::string label = "current";
};

CurrentSeries current_used(const data::Recording& r, const Pack& k) {
  CurrentSeries c;
  if (!r.current_a.empty()) {
    c.i_a = r.current_a;
    c.column = column_of(r, Role::kCurrent);
  } else if (!r.power_w.empty()) {
    c.column = column_of(r, Role::kPower);
    c.label = r.voltage_v.empty() ? "power / the pack's lowest open-circuit voltage" : "power / voltage";
    for (std::size_t n = 0; n < r.power_w.size(); ++n) {
      const double v = r.voltage_v.empty() ? k.ocv_lo_v : r.voltage_v[n];
      c.i_a.push_back(v != 0 ? r.power_w[n] / v : 0.0);
    }
  }
  return c;
}

struct Extremes {
  double discharge_a = 0, charge_a = 0;  // largest of each, both >= 0
};

Extremes extremes(const std::vector<double>& i_a, double limit_a) {
  Extremes e;
  for (double i : i_a) {
    e.discharge_a = std::max(e.discharge_a, std::min(i, limit_a));
    e.charge_a = std::max(e.charge_a, std::min(-i, limit_a));
  }
  return e;
}

std::optional<Finding> check_voltage(const data::Recording& r, const VoltageSeries& s, const Pack& k,
                                     const Extremes& e) {
  // A tenth of the open-circuit span and 2 % of full charge for what the model
  // does not know of the real pack (its OCV, its rest after a step).
  const double margin_v = 0.1 * (k.ocv_hi_v - k.ocv_lo_v) + 0.02 * k.ocv_hi_v;
  const double lo = k.ocv_lo_v - e.discharge_a * k.r_max_ohm - margin_v;
  const double hi = k.ocv_hi_v + e.charge_a * k.r_max_ohm + margin_v;
  auto outside = [&](double factor, std::int64_t* first_line) {
    std::size_t n = 0;
    for (std::size_t i = 0; i < s.v->size(); ++i) {
      const double v = (*s.v)[i] * factor;
      if (v < lo || v > hi) {
        if (n++ == 0 && first_line) *first_line = r.lines[i];
      }
    }
    return n;
  };
  const std::size_t allowed = s.v->size() / 100;  // a logger's odd row is not a wrong unit
  Finding f;
  f.kind = FindingKind::kVoltageRange;
  const std::size_t n_out = outside(1, &f.line);
  if (n_out <= allowed) return std::nullopt;
  const auto [vmin, vmax] = std::minmax_element(s.v->begin(), s.v->end());
  f.detail = fmt::format("{} {:.4g}..{:.4g} V ({} of {} rows outside {:.3g}..{:.3g} V) for a pack of {:.3g}..{:.3g} V "
                         "open-circuit (widened by the file's largest current through {:.3g} ohm)",
                         s.label, *vmin, *vmax, n_out, s.v->size(), lo, hi, k.ocv_lo_v, k.ocv_hi_v, k.r_max_ohm);
  for (const auto& c : candidates(s.column)) {
    if (outside(c.factor, nullptr) <= allowed) {
      f.detail += fmt::format(": is the column in {}?", c.unit);
      f.fix = unit_fix(*c.column, c.unit);
      return f;
    }
  }
  const double ratio = median(*s.v) / (0.5 * (k.ocv_lo_v + k.ocv_hi_v));
  if (ratio > 1.4 && ratio < 20) {
    f.detail += fmt::format(": about {:.2g} times the pack's voltage: is it a string of packs, or is the battery file "
                            "that of a cell or another pack?",
                            ratio);
  } else if (ratio < 0.7 && ratio > 0.05) {
    f.detail += fmt::format(": about 1/{:.2g} of the pack's voltage: is it one cell's, or is the battery file that "
                            "of another pack?",
                            1 / ratio);
  } else {
    f.detail += ": is the battery file that of the pack recorded, and the column its voltage?";
  }
  return f;
}

std::optional<Finding> check_current(const data::Recording& r, const CurrentSeries& c, const Pack& k) {
  std::size_t n_out = 0;
  Finding f;
  f.kind = FindingKind::kCurrentLimit;
  for (std::size_t i = 0; i < c.i_a.size(); ++i) {
    if (std::abs(c.i_a[i]) > k.limit_a && n_out++ == 0) f.line = r.lines[i];
  }
  if (n_out == 0) return std::nullopt;
  const auto [imin, imax] = std::minmax_element(c.i_a.begin(), c.i_a.end());
  const double peak = std::max(std::abs(*imin), std::abs(*imax));
  f.detail = fmt::format("{} {:.4g}..{:.4g} A: {} of {} rows beyond {:g} C = {:.4g} A for a pack of {:.4g} Ah", c.label,
                         *imin, *imax, n_out, c.i_a.size(), kCurrentLimitC, k.limit_a, k.capacity_c / 3600);
  // The smallest change of unit that brings every row within the limit.
  std::optional<Candidate> best;
  for (const auto& cand : candidates(c.column)) {
    if (cand.factor < 1 && peak * cand.factor <= k.limit_a && (!best || cand.factor > best->factor)) best = cand;
  }
  if (best) {
    f.detail += fmt::format(": is the column in {}?", best->unit);
    f.fix = unit_fix(*best->column, best->unit);
  } else {
    f.detail += ": is the battery file that of the pack recorded?";
  }
  return f;
}

// The charge the file moves against the SOC its voltage shows at its start and
// its end (open-circuit voltage ~ V + I R: at rest, or after the RC pairs settle).
struct Balance {
  double soc_v_start = 0, soc_v_end = 0;
  double moved_c = 0;       // integral of the current, discharge positive
  double range_c = 0;       // between the fullest and the emptiest point of the file
  double step_corr = 0;     // correlation of current steps with the voltage's change around them
  std::size_t steps = 0;    // current steps counted in step_corr
};

double soc_at_window(const Pack& k, const std::vector<double>& v, const std::vector<double>& i_a, std::size_t from,
                     std::size_t to) {
  std::vector<double> ocv;
  double soc = 0.5;
  for (int pass = 0; pass < 2; ++pass) {  // R_cp depends on SOC: once at mid, once at the first answer
    ocv.clear();
    const double R_ohm = k.model.params().R_s_ohm + k.model.R_cp(soc);
    for (std::size_t n = from; n < to; ++n) ocv.push_back(v[n] + i_a[n] * R_ohm);
    soc = soc_from_ocv(k, median(ocv));
  }
  return soc;
}

Balance balance_of(const data::Recording& r, const std::vector<double>* v, const std::vector<double>& i_a,
                   const Pack& k) {
  Balance b;
  const std::size_t n = r.size();
  double q = 0, q_min = 0, q_max = 0;
  for (std::size_t m = 1; m < n; ++m) {
    q += i_a[m] * (r.time_s[m] - r.time_s[m - 1]);  // the row's current over the interval ending there
    q_min = std::min(q_min, q);
    q_max = std::max(q_max, q);
  }
  b.moved_c = q;
  b.range_c = q_max - q_min;
  if (v == nullptr || n < 2) return b;
  const std::size_t w = std::clamp<std::size_t>(n / 100, 1, 50);
  b.soc_v_start = soc_at_window(k, *v, i_a, 0, w);
  b.soc_v_end = soc_at_window(k, *v, i_a, n - w, n);
  // A discharge step lowers the voltage: dI dV < 0, whichever row the current is logged at.
  const double min_step_a = 0.05 * k.capacity_c / 3600;
  double s_iv = 0, s_ii = 0, s_vv = 0;
  for (std::size_t m = 1; m + 1 < n; ++m) {
    const double di = i_a[m] - i_a[m - 1];
    if (std::abs(di) < min_step_a) continue;
    const double dv = (*v)[m + 1] - (*v)[m - 1];
    s_iv += di * dv;
    s_ii += di * di;
    s_vv += dv * dv;
    ++b.steps;
  }
  if (s_ii > 0 && s_vv > 0) b.step_corr = s_iv / std::sqrt(s_ii * s_vv);
  return b;
}

Fix sign_fix(const data::Recording& r) {
  Fix f;
  if (r.discharge == data::DischargeSign::kPositive) {
    f.what = Fix::What::kDischargeNegative;
    f.option = "--discharge-negative";
  } else {
    f.what = Fix::What::kDischargePositive;
    f.option = "--discharge-positive";
  }
  return f;
}

// The change of unit of the time or the current column whose factor best
// explains `needed` (what the charge moved should be multiplied by), within a
// factor of 2.5.
std::optional<Candidate> explaining_unit(const data::Recording& r, const CurrentSeries& c, double needed) {
  std::vector<Candidate> all = candidates(column_of(r, Role::kTime));
  for (const auto& cand : candidates(c.column)) all.push_back(cand);
  std::optional<Candidate> best;
  double best_err = std::log10(2.5);
  for (const auto& cand : all) {
    const double err = std::abs(std::log10(cand.factor) - std::log10(needed));
    if (err < best_err) {
      best_err = err;
      best = cand;
    }
  }
  return best;
}

std::string balance_figures(const data::Recording& r, const Balance& b, const Pack& k) {
  return fmt::format("the file moves {:.4g} C ({:.3g} % of the pack's {:.4g} C) over {:.4g} s (median step {:.3g} s) "
                     "while its voltage goes from SOC {:.2f} to {:.2f}",
                     b.moved_c, 100 * b.moved_c / k.capacity_c, k.capacity_c, r.time_s.back() - r.time_s.front(),
                     median_step_s(r.time_s), b.soc_v_start, b.soc_v_end);
}

void add_unit_cause(Finding& f, const std::optional<Candidate>& unit, double needed) {
  if (unit) {
    const bool time = unit->column->role == Role::kTime;
    f.detail += fmt::format(": is the {} column in {}?", time ? "time" : "current", unit->unit);
    f.fix = unit_fix(*unit->column, unit->unit);
  } else {
    f.detail += fmt::format(": the time axis or the current is about {:.3g} times too {} (a time column of samples "
                            "at another rate?), or the battery file is not that of the pack recorded",
                            needed > 1 ? needed : 1 / needed, needed > 1 ? "small" : "large");
  }
}

std::optional<Finding> check_balance(const data::Recording& r, const CurrentSeries& c, const Balance& b,
                                     const Pack& k, bool have_voltage) {
  const double dq = b.moved_c / k.capacity_c;
  const double dv = b.soc_v_start - b.soc_v_end;
  // Within 0.15 of SOC, or of one sign and within a factor of 3 (a flight that ends under load reads its
  // last SOC from an unsettled voltage); a wrong unit is a factor of 10 or more.
  const double big = std::max(std::abs(dq), std::abs(dv)), small = std::min(std::abs(dq), std::abs(dv));
  const bool closes = !have_voltage || std::abs(dq - dv) <= 0.15 || (dq * dv > 0 && big <= 3 * small);
  const bool steps_say_flipped = b.steps >= 1 && b.step_corr > 0.3;
  const bool steps_say_right = b.steps >= 1 && b.step_corr < -0.3;
  Finding f;
  if (have_voltage && ((!closes && std::abs(dv) >= 0.1 && dq / dv < -0.3 && !steps_say_right) ||
                       (closes && std::abs(dv) < 0.1 && steps_say_flipped && b.steps >= 3))) {
    f.kind = FindingKind::kCurrentSign;
    f.detail = balance_figures(r, b, k) +
               fmt::format(", and at its {} current steps the voltage {} with the discharge current (correlation "
                           "{:+.2f}): is discharge counted {} in the file?",
                           b.steps, b.step_corr > 0 ? "rises" : "falls", b.step_corr,
                           r.discharge == data::DischargeSign::kPositive ? "negative" : "positive");
    f.fix = sign_fix(r);
    return f;
  }
  if (closes) return std::nullopt;
  f.kind = FindingKind::kChargeBalance;
  f.detail = balance_figures(r, b, k) + fmt::format(" ({:.3g} % of its capacity)", 100 * dv);
  const double needed = std::abs(dq) > 1e-12 ? std::abs(dv / dq) : 1e12;
  add_unit_cause(f, explaining_unit(r, c, needed), needed);
  return f;
}

std::optional<Finding> check_charge_range(const data::Recording& r, const CurrentSeries& c, const Balance& b,
                                          const Pack& k) {
  const double ratio = b.range_c / k.capacity_c;
  if (ratio <= kSocHigh - kSocLow) return std::nullopt;
  Finding f;
  f.kind = FindingKind::kChargeRange;
  f.detail = fmt::format("the file moves {:.4g} C between its fullest and its emptiest point over {:.4g} s (median "
                         "step {:.3g} s), {:.3g} times the pack's usable {:.4g} C",
                         b.range_c, r.time_s.back() - r.time_s.front(), median_step_s(r.time_s), ratio, k.capacity_c);
  // The smallest change of unit that brings the charge within the pack's.
  std::optional<Candidate> best;
  std::vector<Candidate> all = candidates(column_of(r, Role::kTime));
  for (const auto& cand : candidates(c.column)) all.push_back(cand);
  for (const auto& cand : all) {
    if (cand.factor < 1 && ratio * cand.factor <= kSocHigh - kSocLow && (!best || cand.factor > best->factor)) {
      best = cand;
    }
  }
  add_unit_cause(f, best, 1 / ratio);
  return f;
}

}  // namespace

std::string_view to_string(FindingKind k) {
  switch (k) {
    case FindingKind::kVoltageRange: return "voltage range";
    case FindingKind::kCurrentLimit: return "current limit";
    case FindingKind::kCurrentSign: return "current sign";
    case FindingKind::kChargeBalance: return "charge balance";
    case FindingKind::kChargeRange: return "charge range";
    case FindingKind::kSocRange: return "SOC range";
  }
  return "?";
}

std::vector<Finding> check_recording(const data::Recording& r, const BatteryParams& p, Use use) {
  std::vector<Finding> out;
  if (r.size() == 0) return out;
  const Pack k = pack_of(p);
  const CurrentSeries current = current_used(r, k);
  const Extremes e = extremes(current.i_a, k.limit_a);
  bool voltage_ok = true;
  const std::vector<VoltageSeries> volts = voltages_used(r, use);
  for (const auto& s : volts) {
    if (auto f = check_voltage(r, s, k, e)) {
      out.push_back(std::move(*f));
      voltage_ok = false;
    }
  }
  if (current.i_a.empty()) return out;
  if (auto f = check_current(r, current, k)) {
    out.push_back(std::move(*f));
    return out;  // the charge follows from a current already wrong
  }
  const bool have_voltage = voltage_ok && !volts.empty();
  const Balance b = balance_of(r, have_voltage ? volts.front().v : nullptr, current.i_a, k);
  if (auto f = check_balance(r, current, b, k, have_voltage)) {
    out.push_back(std::move(*f));
    return out;
  }
  // A profile may drive the model past empty (simulate stops at --cutoff-v); recorded data cannot.
  if (use != Use::kProfile) {
    if (auto f = check_charge_range(r, current, b, k)) out.push_back(std::move(*f));
  }
  return out;
}

std::optional<Finding> check_soc_estimate(double soc, double time_s, std::int64_t line) {
  if (soc >= kSocLow && soc <= kSocHigh) return std::nullopt;
  Finding f;
  f.kind = FindingKind::kSocRange;
  f.line = line;
  f.detail = fmt::format("the estimated SOC is {:.4g} at {:.6g} s, outside {:g}..{:g}: the data do not describe this "
                         "pack (another battery file, a column's unit or sign, or the initial SOC)",
                         soc, time_s, kSocLow, kSocHigh);
  return f;
}

std::string describe(const std::vector<Finding>& findings, const std::string& battery_path) {
  std::string out = fmt::format("the data do not fit the pack of {}:", battery_path);
  for (const auto& f : findings) {
    out += fmt::format("\n  {}{}: {}", to_string(f.kind), f.line > 0 ? fmt::format(" (from line {})", f.line) : "",
                       f.detail);
    if (f.fix) out += fmt::format("\n    to read it so: {}", f.fix->option);
  }
  return out;
}

void refuse_if_any(const std::vector<Finding>& findings, const std::string& data_path,
                   const std::string& battery_path) {
  if (findings.empty()) return;
  throw InputError(data_path, findings.front().line, describe(findings, battery_path));
}

}  // namespace hilstand::datacheck
