// The cross-checks of a reading (reading_check.h), moved out of Runner::loop
// unchanged: the same thresholds, the same order, the same reasons.
#include "runner/reading_check.h"

#include <fmt/format.h>

#include <chrono>
#include <cmath>

namespace hilstand {
namespace {

ReadingVerdict verdict(ReadingVerdict::Kind kind, std::string reason) { return {kind, std::move(reason)}; }

}  // namespace

bool over_in_window(std::deque<double>& times_s, double time_s, double window_s, int max) {
  times_s.push_back(time_s);
  while (!times_s.empty() && times_s.front() <= time_s - window_s) times_s.pop_front();
  if (static_cast<int>(times_s.size()) > max) return true;
  return false;
}

ReadingCheck::ReadingCheck(const RunPlan& plan)
    : plan_(plan), window_s_(std::chrono::duration<double>(plan.plausibility.window).count()) {}

ReadingVerdict ReadingCheck::plausible(const StandReading& r, double time_s) const {
  using Kind = ReadingVerdict::Kind;
  // Checked before the reading is used for anything: a negative or absent
  // voltage is never a cut-off, and no limit is judged on a value that cannot be.
  auto finite = [&](double v, const std::string& what) -> std::string {
    return std::isfinite(v) ? std::string() : fmt::format("{} is not a number ({}) at {:.1f} s", what, v, time_s);
  };
  std::string why = finite(r.cycler_current_a, "the cycler current (4,7)");
  if (why.empty()) why = finite(r.string_voltage_v, "the string voltage (4,7)");
  if (why.empty()) why = finite(r.battery_current_a, "the battery current (aux input)");
  for (std::size_t p = 0; why.empty() && p < r.pack_voltage_v.size(); ++p) {
    why = finite(r.pack_voltage_v[p], fmt::format("pack {} voltage (aux input {})", p + 1, p + 1));
  }
  if (!why.empty()) return verdict(Kind::kNotANumber, std::move(why));
  for (std::size_t p = 0; p < r.pack_voltage_v.size(); ++p) {
    const double v = r.pack_voltage_v[p];
    if (v < 0 || v > plan_.limits.pack_max_voltage_v) {
      return verdict(Kind::kPackVoltageOutOfRange,
                     fmt::format("pack {} voltage {:.3f} V (aux input {}) at {:.1f} s is outside 0..{:.2f} V (the pack "
                                 "limit): the reading is not believed; check the sense wiring",
                                 p + 1, v, p + 1, time_s, plan_.limits.pack_max_voltage_v));
    }
  }
  const double string_max_v = static_cast<double>(plan_.packs) * plan_.limits.pack_max_voltage_v;
  if (r.string_voltage_v < 0 || r.string_voltage_v > string_max_v) {
    return verdict(Kind::kStringVoltageOutOfRange,
                   fmt::format("string voltage {:.3f} V (4,7) at {:.1f} s is outside 0..{:.2f} V: the reading is not "
                               "believed",
                               r.string_voltage_v, time_s, string_max_v));
  }
  const double charge_limit_a = plan_.limits.max_charge_current_a + plan_.plausibility.charge_tolerance_a;
  if (r.battery_current_a < -charge_limit_a || r.cycler_current_a < -charge_limit_a) {
    const bool battery = r.battery_current_a < -charge_limit_a;
    return verdict(Kind::kChargeCurrent,
                   fmt::format("charge current {:.2f} A ({}) at {:.1f} s: the experiment allows {:.1f} A of charge; is "
                               "another client driving the channel?",
                               battery ? -r.battery_current_a : -r.cycler_current_a,
                               battery ? "battery current, aux input" : "cycler current (4,7)", time_s,
                               plan_.limits.max_charge_current_a));
  }
  return {};
}

ReadingVerdict ReadingCheck::against_plan(const StandReading& reading, double time_s, const Commanded& commanded) {
  using Kind = ReadingVerdict::Kind;
  const PlausibilitySettings& ps = plan_.plausibility;
  const SafetyLimits& limits = plan_.limits;
  for (std::size_t p = 0; p < reading.pack_voltage_v.size(); ++p) {
    if (reading.pack_voltage_v[p] <= limits.pack_min_voltage_v) {
      return verdict(Kind::kCutoff, fmt::format("pack {} reached {:.3f} V (cut-off {:.2f} V) at {:.1f} s", p + 1,
                                                reading.pack_voltage_v[p], limits.pack_min_voltage_v, time_s));
    }
  }
  if (reading.battery_current_a > limits.max_discharge_current_a) {
    return verdict(Kind::kDischargeCurrent, fmt::format("battery current {:.2f} A above the {:.1f} A limit at {:.1f} s",
                                                        reading.battery_current_a, limits.max_discharge_current_a,
                                                        time_s));
  }
  // The relays, by current balance (the board answers nothing): the residual
  // must be what the connected resistance draws, V / R, or 0 when all is open.
  const double connected_ohm = commanded.connected_ohm;
  const double residual_a = reading.battery_current_a - reading.cycler_current_a;
  const double expected_a = is_open_circuit(connected_ohm) ? 0.0 : reading.string_voltage_v / connected_ohm;
  const double balance_tol_a = ps.balance_tolerance_a + ps.balance_tolerance_fraction * std::abs(expected_a);
  balance_misses_ = std::abs(residual_a - expected_a) > balance_tol_a ? balance_misses_ + 1 : 0;
  if (balance_misses_ >= ps.balance_debounce_samples) {
    return verdict(Kind::kCurrentBalance,
                   fmt::format("current balance off at {:.1f} s: battery minus cycler current is {:.2f} A for {} "
                               "readings, expected {:.2f} A ({}); {}",
                               time_s, residual_a, balance_misses_, expected_a,
                               !is_open_circuit(connected_ohm)
                                   ? fmt::format("{:g} ohm connected at {:.2f} V", connected_ohm, reading.string_voltage_v)
                                   : std::string("all relays open"),
                               residual_a > expected_a ? "a resistor we did not connect is across the string (a relay "
                                                         "stuck closed, or another client closed it)"
                                                       : "the resistor we connected draws no current (a relay stuck "
                                                         "open, or the board ignores commands)"));
  }
  // The cycler, against the set point it took.
  const double setpoint_a = commanded.setpoint_a;
  const double sp_tol_a = ps.setpoint_tolerance_a + ps.setpoint_tolerance_fraction * std::abs(setpoint_a);
  const double sp_error_a = std::abs(reading.cycler_current_a - setpoint_a);
  setpoint_misses_ = sp_error_a > sp_tol_a ? setpoint_misses_ + 1 : 0;
  if (sp_error_a > ps.setpoint_outlier_factor * sp_tol_a &&
      over_in_window(outlier_times_s_, time_s, window_s_, ps.max_setpoint_outliers)) {
    return verdict(Kind::kSetPointOutliers,
                   fmt::format("the cycler current does not follow its set point: more than {} readings off it by over "
                               "{:.2f} A within {:g} s, the last {:.2f} A measured (4,7) at {:.1f} s with {:.2f} A set; "
                               "is another client driving the channel?",
                               ps.max_setpoint_outliers, ps.setpoint_outlier_factor * sp_tol_a, window_s_,
                               reading.cycler_current_a, time_s, setpoint_a));
  }
  if (setpoint_misses_ >= ps.setpoint_debounce_samples) {
    return verdict(Kind::kSetPointNotFollowed,
                   fmt::format("the cycler current does not follow its set point: {:.2f} A measured (4,7), {:.2f} A "
                               "set, for {} readings to {:.1f} s (tolerance {:.2f} A); is another client driving the "
                               "channel?",
                               reading.cycler_current_a, setpoint_a, setpoint_misses_, time_s, sp_tol_a));
  }
  return {};
}

}  // namespace hilstand
