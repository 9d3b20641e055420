#include "demand/power_demand.h"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <stdexcept>
#include <string>

namespace hilstand {

std::optional<BatteryStringId> parse_battery_string_id(std::string_view s) {
  std::string lower(s);
  std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char c) { return std::tolower(c); });
  if (lower == "b12" || lower == "b1,2") return BatteryStringId::kB12;
  if (lower == "b34" || lower == "b3,4") return BatteryStringId::kB34;
  return std::nullopt;
}

std::string_view battery_string_name(BatteryStringId id) { return id == BatteryStringId::kB12 ? "B1,2" : "B3,4"; }

FlightCondition flight_condition_at(const FlightPlan& plan, double t_s) {
  // A tolerance far below any sample step, so k * dt landing a rounding error
  // short of a boundary still reads the next segment.
  constexpr double kBoundaryTolerance_s = 1e-9;
  double start_s = 0;
  const double t = std::max(t_s, 0.0);
  for (std::size_t i = 0; i < plan.segments.size(); ++i) {
    const FlightSegment& s = plan.segments[i];
    const bool last = i + 1 == plan.segments.size();
    if (t < start_s + s.duration_s - kBoundaryTolerance_s || last) {
      const double tau = std::min(t - start_s, s.duration_s);
      return {s.initial_airspeed_m_s + s.acceleration_m_s2 * tau, s.acceleration_m_s2, s.climb_angle_rad, i};
    }
    start_s += s.duration_s;
  }
  return {};
}

double drag_n(const AircraftParams& a, double v, double alpha) {
  if (v < a.low_speed_limit_m_s) return a.low_speed_slope_n_s_per_m * v;  // take-off and landing, below Eq. 6
  return a.c1_n + a.c2_n_s_per_m * v + a.c3_n_s2_per_m2 * v * v + a.c4_n_per_rad * alpha;  // Eq. 6
}

double thrust_n(const AircraftParams& a, const FlightCondition& c) {
  // Eq. 5: T = D(v, alpha) + m g sin(alpha) + m vdot
  return drag_n(a, c.airspeed_m_s, c.climb_angle_rad) + a.mass_kg * a.g_m_s2 * std::sin(c.climb_angle_rad) +
         a.mass_kg * c.acceleration_m_s2;
}

double esc_power_w(const AircraftParams& a, const FlightCondition& c) {
  // Eq. 11: P_ESC = v T / (eta_e eta_p). Eq. 8 is misprinted as eta_e * P_p;
  // input power must exceed output power, so both efficiencies divide.
  return c.airspeed_m_s * thrust_n(a, c) / (a.eta_e * a.eta_p);
}

double string_share(const AircraftParams& a, BatteryStringId id) {
  // Eq. 12, from Eqs. 9-10: P_B1,2 = lambda P_B3,4 and P_ESC = P_B1,2 + P_B3,4.
  return id == BatteryStringId::kB12 ? a.lambda / (1.0 + a.lambda) : 1.0 / (1.0 + a.lambda);
}

double string_power_w(const FlightPlan& plan, BatteryStringId id, double t_s) {
  const double p_esc_w = esc_power_w(plan.aircraft, flight_condition_at(plan, t_s));
  return std::max(0.0, string_share(plan.aircraft, id) * p_esc_w);  // the ESCs do not regenerate
}

PowerDemand::PowerDemand(std::vector<double> median_w, double dt_s, double lower_fraction, double upper_fraction)
    : median_w_(std::move(median_w)), dt_s_(dt_s), lower_fraction_(lower_fraction), upper_fraction_(upper_fraction) {
  if (median_w_.size() < 2) throw std::invalid_argument("PowerDemand needs at least two samples");
  if (!(dt_s_ > 0)) throw std::invalid_argument("PowerDemand needs a positive dt_s");
}

std::size_t PowerDemand::index_at(double t_s) const {
  if (!(t_s > 0)) return 0;
  const double k = std::floor(t_s / dt_s_ + 1e-9);
  return std::min(static_cast<std::size_t>(k), size() - 1);
}

double PowerDemand::energy_wh(DemandCase c, double from_s) const {
  double j = 0;
  for (std::size_t k = index_at(from_s); k + 1 < size(); ++k) j += median_w_[k];
  return j * dt_s_ * scale(c) / 3600.0;
}

PowerDemand sample_power_demand(const FlightPlan& plan, BatteryStringId id, const DemandOptions& options) {
  if (!(options.dt_s > 0)) throw std::invalid_argument("sample_power_demand: dt_s must be positive");
  const auto n = static_cast<std::size_t>(std::llround(plan.duration_s() / options.dt_s));
  std::vector<double> median_w(n + 1);
  for (std::size_t k = 0; k <= n; ++k) median_w[k] = string_power_w(plan, id, static_cast<double>(k) * options.dt_s);
  return PowerDemand(std::move(median_w), options.dt_s, options.lower_fraction.value_or(plan.lower_fraction),
                     options.upper_fraction.value_or(plan.upper_fraction));
}

std::vector<std::string> replay_against_demand(const ReplayedLoad& replayed, const PowerDemand& demand,
                                               double length_tolerance_s) {
  std::vector<std::string> out;
  const double plan_s = demand.end_s();
  if (std::abs(replayed.duration_s - plan_s) > length_tolerance_s) {
    out.push_back(fmt::format("the replayed profile lasts {:.1f} s and the flight plan the prognoser predicts with "
                              "{:.1f} s (more than the {:.0f} s between predictions apart): its end of mission is "
                              "not the run's",
                              replayed.duration_s, plan_s, length_tolerance_s));
  }
  const double median = demand.energy_wh();
  const double lo = median * (1 - demand.lower_fraction()), hi = median * (1 + demand.upper_fraction());
  if (replayed.energy_wh < lo || replayed.energy_wh > hi) {
    out.push_back(fmt::format("the replayed profile draws {:.1f} Wh from the string, {:.0f} % of the flight plan's "
                              "{:.1f} Wh, outside its bounds (-{:.0f} % / +{:.0f} %): the predictions are for another "
                              "load",
                              replayed.energy_wh, median > 0 ? 100 * replayed.energy_wh / median : 0.0, median,
                              100 * demand.lower_fraction(), 100 * demand.upper_fraction()));
  }
  return out;
}

}  // namespace hilstand
