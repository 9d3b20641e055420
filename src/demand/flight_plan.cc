#include "demand/flight_plan.h"

#include <fmt/format.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "common/error.h"
#include "common/toml_reader.h"

namespace hilstand {
namespace {

constexpr double kPi = 3.14159265358979323846;

std::string read_text(const std::string& path, std::string_view what) {
  // A directory opens, then throws std::ios_base::failure on the first read
  // (aircraft = "" names the plan's own directory); a FIFO would block.
  std::error_code ec;
  if (std::filesystem::exists(path, ec) && !std::filesystem::is_regular_file(path, ec)) {
    throw InputError(path, 0, fmt::format("the {} path names a directory or a device, not a file", what));
  }
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, 0, fmt::format("cannot open {} for reading", what));
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// Reports a value outside its range at the key that set it.
void require(TomlReader& r, const toml::table& t, std::string_view key, const std::optional<double>& v, bool ok,
             std::string_view expected) {
  if (v && !ok) r.error(r.node(t, key), fmt::format("'{}' {}, is {}", key, expected, *v));
}

// [aircraft] with its [aircraft.drag] sub-table, in an aircraft file or inline in a plan.
AircraftParams read_aircraft(TomlReader& r, const toml::table& a) {
  AircraftParams p;
  r.check_keys(a, {"name", "source", "mass", "gravity", "eta_p", "eta_e", "lambda", "drag"}, "[aircraft]");
  p.name = r.string(a, "name", false).value_or("");
  r.string(a, "source", false);
  const auto mass = r.quantity(a, "mass", Dimension::kMass);
  require(r, a, "mass", mass, mass && *mass > 0, "must be positive");
  if (mass) p.mass_kg = *mass;
  if (const auto g = r.quantity(a, "gravity", Dimension::kAcceleration, false)) {
    require(r, a, "gravity", g, *g > 0, "must be positive");
    p.g_m_s2 = *g;
  }
  for (auto [key, field] : {std::pair{"eta_p", &AircraftParams::eta_p}, std::pair{"eta_e", &AircraftParams::eta_e}}) {
    const auto eta = r.number(a, key);
    require(r, a, key, eta, eta && *eta > 0 && *eta <= 1, "is an efficiency: it must be in (0, 1]");
    if (eta) p.*field = *eta;
  }
  const auto lambda = r.number(a, "lambda");
  require(r, a, "lambda", lambda, lambda && *lambda > 0, "(P_B1,2 / P_B3,4, Eq. 10) must be positive");
  if (lambda) p.lambda = *lambda;
  if (const auto* d = r.table(a, "drag")) {
    r.check_keys(*d, {"c1", "c2", "c3", "c4", "low_speed_limit", "low_speed_slope"}, "[aircraft.drag]");
    // The fit's coefficients carry mixed units (N, N s/m, N s2/m2, N/rad): bare numbers in SI.
    if (auto v = r.number(*d, "c1")) p.c1_n = *v;
    if (auto v = r.number(*d, "c2")) p.c2_n_s_per_m = *v;
    if (auto v = r.number(*d, "c3")) p.c3_n_s2_per_m2 = *v;
    if (auto v = r.number(*d, "c4")) p.c4_n_per_rad = *v;
    if (auto v = r.quantity(*d, "low_speed_limit", Dimension::kSpeed, false)) {
      require(r, *d, "low_speed_limit", v, *v >= 0, "must not be negative");
      p.low_speed_limit_m_s = *v;
    }
    if (auto v = r.number(*d, "low_speed_slope", false)) {
      require(r, *d, "low_speed_slope", v, *v >= 0, "(N per m/s) must not be negative");
      p.low_speed_slope_n_s_per_m = *v;
    }
  }
  return p;
}

void read_segments(TomlReader& r, const toml::table& root, FlightPlan& plan) {
  const toml::node* n = root.get("segment");
  if (!n) {
    r.error_at_file("missing [[segment]] tables: a plan needs at least one segment");
    return;
  }
  const toml::array* segments = n->as_array();
  if (!segments || !segments->is_array_of_tables() || segments->empty()) {
    r.error(n, "'segment' must be an array of tables, written [[segment]]");
    return;
  }
  std::optional<double> previous_final_m_s;
  for (std::size_t i = 0; i < segments->size(); ++i) {
    const toml::table& s = *segments->get(i)->as_table();
    FlightSegment seg;
    const std::string where = fmt::format("[[segment]] #{}", i + 1);
    r.check_keys(s, {"name", "duration", "climb_angle", "airspeed", "acceleration"}, where);
    seg.name = r.string(s, "name", false).value_or(fmt::format("segment {}", i + 1));
    const auto duration = r.quantity(s, "duration", Dimension::kTime);
    require(r, s, "duration", duration, duration && *duration > 0, "must be positive");
    const auto angle = r.quantity(s, "climb_angle", Dimension::kAngle);
    require(r, s, "climb_angle", angle, angle && std::abs(*angle) < kPi / 2, "must be within +-90 deg");
    const auto airspeed = r.quantity(s, "airspeed", Dimension::kSpeed, false);
    require(r, s, "airspeed", airspeed, airspeed && *airspeed >= 0, "must not be negative");
    const auto accel = r.quantity(s, "acceleration", Dimension::kAcceleration, false);
    seg.duration_s = duration.value_or(0);
    seg.climb_angle_rad = angle.value_or(0);
    seg.acceleration_m_s2 = accel.value_or(0);
    if (airspeed) {
      seg.initial_airspeed_m_s = *airspeed;
    } else if (i == 0) {
      r.error(s.source(), "the first segment needs 'airspeed' (later ones may omit it to continue from the previous one)");
    } else {
      seg.airspeed_continued = true;
      seg.initial_airspeed_m_s = previous_final_m_s.value_or(0);
    }
    if (duration && seg.final_airspeed_m_s() < -1e-9) {
      r.error(r.node(s, accel ? "acceleration" : "duration"),
              fmt::format("airspeed would fall below zero in {} ({:.3g} m/s at its end): shorten it or "
                          "lower the deceleration", where, seg.final_airspeed_m_s()));
    }
    previous_final_m_s = seg.final_airspeed_m_s();
    plan.segments.push_back(seg);
  }
}

void read_uncertainty(TomlReader& r, const toml::table& root, FlightPlan& plan) {
  const auto* u = r.table(root, "uncertainty", false);
  if (!u) return;
  r.check_keys(*u, {"lower", "upper"}, "[uncertainty]");
  for (auto [key, field] : {std::pair{"lower", &FlightPlan::lower_fraction}, std::pair{"upper", &FlightPlan::upper_fraction}}) {
    const auto f = r.number(*u, key, false);
    require(r, *u, key, f, f && *f >= 0 && *f < 1, "is a fraction of the median demand: it must be in [0, 1)");
    if (f) plan.*field = *f;
  }
}

}  // namespace

double FlightPlan::duration_s() const {
  double d = 0;
  for (const auto& s : segments) d += s.duration_s;
  return d;
}

double FlightPlan::segment_start_s(std::size_t segment) const {
  double t = 0;
  for (std::size_t i = 0; i < segment && i < segments.size(); ++i) t += segments[i].duration_s;
  return t;
}

AircraftParams parse_aircraft_file(const std::string& path, std::string_view text) {
  TomlReader r(path, text);
  r.throw_if_errors();
  r.check_keys(r.root(), {"aircraft"}, "the aircraft file");
  AircraftParams p;
  if (const auto* a = r.table(r.root(), "aircraft")) p = read_aircraft(r, *a);
  r.throw_if_errors();
  return p;
}

AircraftParams load_aircraft_file(const std::string& path) {
  return parse_aircraft_file(path, read_text(path, "aircraft file"));
}

FlightPlan parse_flight_plan(const std::string& path, std::string_view text) {
  return parse_flight_plan(path, text, [](const std::string& p) { return read_text(p, "aircraft file"); });
}

FlightPlan parse_flight_plan(const std::string& path, std::string_view text,
                             const std::function<std::string(const std::string& aircraft_path)>& read_aircraft_file) {
  TomlReader r(path, text);
  r.throw_if_errors();
  FlightPlan plan;
  plan.path = path;
  const toml::table& root = r.root();
  r.check_keys(root, {"plan", "aircraft", "uncertainty", "segment"}, "the flight-plan file");
  std::optional<std::string> aircraft_file;
  if (const auto* meta = r.table(root, "plan")) {
    r.check_keys(*meta, {"name", "source", "aircraft"}, "[plan]");
    plan.name = r.string(*meta, "name").value_or("");
    plan.source = r.string(*meta, "source", false).value_or("");
    aircraft_file = r.string(*meta, "aircraft", false);
    const auto* inline_aircraft = root.get_as<toml::table>("aircraft");
    if (aircraft_file && inline_aircraft) {
      r.error(inline_aircraft->source(), "give either [plan] aircraft = \"file\" or an inline [aircraft], not both");
    } else if (aircraft_file) {
      plan.aircraft_path = (std::filesystem::path(path).parent_path() / *aircraft_file).string();
      try {
        plan.aircraft_text = read_aircraft_file(plan.aircraft_path);
        plan.aircraft = parse_aircraft_file(plan.aircraft_path, plan.aircraft_text);
      } catch (const InputError& e) {
        r.error(r.node(*meta, "aircraft"),
                fmt::format("aircraft file '{}' could not be loaded:\n{}", plan.aircraft_path, e.what()));
      }
    } else if (inline_aircraft) {
      plan.aircraft = read_aircraft(r, *inline_aircraft);
    } else {
      r.error(meta->source(), "no aircraft: add aircraft = \"../aircraft/<name>.toml\" to [plan] or an inline [aircraft]");
    }
  }
  read_uncertainty(r, root, plan);
  read_segments(r, root, plan);
  r.throw_if_errors();
  return plan;
}

FlightPlan load_flight_plan(const std::string& path) {
  return parse_flight_plan(path, read_text(path, "flight-plan file"));
}

}  // namespace hilstand
