#pragma once
// Flight plans (profiles/flightplans/*.toml) and aircraft constants
// (profiles/aircraft/*.toml): the inputs of the paper's power-demand model,
// Section 4, Eqs. 5-12. See src/demand/README.md for the file format.

#include <optional>
#include <functional>
#include <string>
#include <string_view>
#include <vector>

namespace hilstand {

// Aircraft constants of Eqs. 5-12, SI units.
struct AircraftParams {
  std::string name;
  double mass_kg = 0;
  double g_m_s2 = 9.80665;
  // Drag fit, Eq. 6: D = c1 + c2 v + c3 v^2 + c4 alpha for v >= low_speed_limit,
  // D = low_speed_slope * v below it (take-off and landing).
  double c1_n = 0;
  double c2_n_s_per_m = 0;
  double c3_n_s2_per_m2 = 0;
  double c4_n_per_rad = 0;
  double low_speed_limit_m_s = 15;
  double low_speed_slope_n_s_per_m = 3;
  double eta_p = 0;   // propeller efficiency, Eq. 7
  double eta_e = 0;   // motor and ESC efficiency, Eq. 8 (as used in Eq. 11)
  double lambda = 0;  // P_B1,2 / P_B3,4, Eq. 10
};

// One segment: airspeed v(t) = v0 + vdot * (t - start), climb angle constant.
struct FlightSegment {
  std::string name;
  double duration_s = 0;
  double climb_angle_rad = 0;
  double initial_airspeed_m_s = 0;  // resolved: given, or the previous segment's final airspeed
  bool airspeed_continued = false;  // true when the file left it to the previous segment
  double acceleration_m_s2 = 0;

  double final_airspeed_m_s() const { return initial_airspeed_m_s + acceleration_m_s2 * duration_s; }
};

struct FlightPlan {
  std::string path;
  std::string name;
  std::string source;
  std::string aircraft_path;  // the referenced aircraft file, empty when inline
  std::string aircraft_text;  // that file's bytes as read (stored with a run)
  AircraftParams aircraft;
  std::vector<FlightSegment> segments;
  // Section 4.1: bounds at (1 - lower) and (1 + upper) times the median demand.
  double lower_fraction = 0.30;
  double upper_fraction = 0.30;

  double duration_s() const;
  double segment_start_s(std::size_t segment) const;
};

// Loads and checks a plan. Every problem (syntax, missing or unknown key, wrong
// unit, a value out of range, a problem in the referenced aircraft file) is
// reported at once in one InputError, each as file:line:column.
FlightPlan load_flight_plan(const std::string& path);
// The same from text in memory; `path` names it in messages and anchors the
// aircraft file's relative path.
FlightPlan parse_flight_plan(const std::string& path, std::string_view text);
// As above, the aircraft file's bytes given by `read_aircraft` (its path as
// the plan resolves it), e.g. from a run's stored inputs. It throws InputError
// for a file it does not have.
FlightPlan parse_flight_plan(const std::string& path, std::string_view text,
                             const std::function<std::string(const std::string& aircraft_path)>& read_aircraft);

AircraftParams load_aircraft_file(const std::string& path);
AircraftParams parse_aircraft_file(const std::string& path, std::string_view text);

}  // namespace hilstand
