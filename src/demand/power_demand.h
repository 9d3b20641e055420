#pragma once
// Future battery power demand from a flight plan (paper Section 4, Eqs. 5-12),
// with the median and the lower/upper bounds of Section 4.1, sampled at a fixed
// step for the predictor.

#include <cstddef>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "demand/flight_plan.h"

namespace hilstand {

// The two series battery strings of the Edge-540T (paper Fig. 2).
enum class BatteryStringId { kB12, kB34 };
// "b12" or "b34" (case-insensitive); nullopt otherwise.
std::optional<BatteryStringId> parse_battery_string_id(std::string_view s);
std::string_view battery_string_name(BatteryStringId id);  // "B1,2" / "B3,4"

enum class DemandCase { kLower, kMedian, kUpper };

// The aircraft's state at one instant of the plan.
struct FlightCondition {
  double airspeed_m_s = 0;
  double acceleration_m_s2 = 0;
  double climb_angle_rad = 0;
  std::size_t segment = 0;
};
// Times before 0 read as 0, times after the end as the end of the last segment.
// A segment covers [start, start + duration): at a boundary the next one rules.
FlightCondition flight_condition_at(const FlightPlan& plan, double t_s);

double drag_n(const AircraftParams& a, double airspeed_m_s, double climb_angle_rad);  // Eq. 6
double thrust_n(const AircraftParams& a, const FlightCondition& c);                  // Eq. 5
// Net ESC input power, Eq. 11, not clamped (negative when the plan decelerates
// and descends hard enough to need no thrust).
double esc_power_w(const AircraftParams& a, const FlightCondition& c);
double string_share(const AircraftParams& a, BatteryStringId id);  // Eq. 12: lambda/(1+lambda) or 1/(1+lambda)
// The median demand on one string at time t: Eq. 12 of Eq. 11, clamped at 0.
double string_power_w(const FlightPlan& plan, BatteryStringId id, double t_s);

struct DemandOptions {
  double dt_s = 0.1;
  std::optional<double> lower_fraction;  // default: the plan's ([uncertainty] lower, 0.30)
  std::optional<double> upper_fraction;
};

// One string's demand sampled at t_k = k dt, k = 0..N with N = round(end / dt).
// Sample k is held over [t_k, t_k+1) (zero-order hold, as the cycler and the
// predictor step); sample N is the demand at the plan's end instant and closes
// the series, so energies sum samples 0..N-1.
class PowerDemand {
 public:
  PowerDemand(std::vector<double> median_w, double dt_s, double lower_fraction, double upper_fraction);

  double dt_s() const { return dt_s_; }
  std::size_t size() const { return median_w_.size(); }  // N + 1
  double end_s() const { return static_cast<double>(size() - 1) * dt_s_; }
  double time_s(std::size_t k) const { return static_cast<double>(k) * dt_s_; }
  double lower_fraction() const { return lower_fraction_; }
  double upper_fraction() const { return upper_fraction_; }
  const std::vector<double>& median_w() const { return median_w_; }

  double scale(DemandCase c) const {
    return c == DemandCase::kLower ? 1.0 - lower_fraction_ : c == DemandCase::kUpper ? 1.0 + upper_fraction_ : 1.0;
  }
  double power_w(std::size_t k, DemandCase c = DemandCase::kMedian) const { return median_w_[k] * scale(c); }
  // The sample in force at t (floor(t / dt), clamped to 0..N).
  std::size_t index_at(double t_s) const;
  double power_at_w(double t_s, DemandCase c = DemandCase::kMedian) const { return power_w(index_at(t_s), c); }
  // Energy from from_s to the end of the plan, in Wh (zero-order hold).
  double energy_wh(DemandCase c = DemandCase::kMedian, double from_s = 0) const;

 private:
  std::vector<double> median_w_;
  double dt_s_;
  double lower_fraction_;
  double upper_fraction_;
};

PowerDemand sample_power_demand(const FlightPlan& plan, BatteryStringId id, const DemandOptions& options = {});

// What was (or will be) replayed, to set against the demand the prognoser
// predicts with: the profile's length and its energy from the string.
struct ReplayedLoad {
  double duration_s = 0;
  double energy_wh = 0;
};
// One sentence for each of length and energy where the replayed load is not
// the demand's flight: a length that differs from the plan's by more than
// length_tolerance_s (the prediction interval: the end of mission predicted is
// then another instant), an energy outside the demand's bounds (median x
// (1 - lower) .. x (1 + upper)). Empty when both agree. The predictions then
// answer for a flight that is not the one flown: `validate` and the report say so.
std::vector<std::string> replay_against_demand(const ReplayedLoad& replayed, const PowerDemand& demand,
                                               double length_tolerance_s);

}  // namespace hilstand
