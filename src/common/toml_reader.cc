#include "common/toml_reader.h"

#include <fmt/format.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "common/error.h"

namespace hilstand {
namespace {

struct UnitEntry {
  Dimension dimension;
  std::string_view spelling;
  double to_si;
};

constexpr double kPi = 3.14159265358979323846;

constexpr UnitEntry kUnits[] = {
    {Dimension::kCharge, "C", 1.0},
    {Dimension::kCharge, "As", 1.0},
    {Dimension::kCharge, "Ah", 3600.0},
    {Dimension::kCharge, "mAh", 3.6},
    {Dimension::kCapacitance, "F", 1.0},
    {Dimension::kResistance, "ohm", 1.0},
    {Dimension::kResistance, "Ω", 1.0},
    {Dimension::kResistance, "mohm", 1e-3},
    {Dimension::kResistance, "mΩ", 1e-3},
    {Dimension::kVoltage, "V", 1.0},
    {Dimension::kVoltage, "mV", 1e-3},
    {Dimension::kCurrent, "A", 1.0},
    {Dimension::kCurrent, "mA", 1e-3},
    {Dimension::kPower, "W", 1.0},
    {Dimension::kPower, "kW", 1e3},
    {Dimension::kEnergy, "J", 1.0},
    {Dimension::kEnergy, "Wh", 3600.0},
    {Dimension::kTime, "s", 1.0},
    {Dimension::kTime, "ms", 1e-3},
    {Dimension::kTime, "min", 60.0},
    {Dimension::kTime, "h", 3600.0},
    {Dimension::kMass, "kg", 1.0},
    {Dimension::kMass, "g", 1e-3},
    {Dimension::kMass, "lb", 0.45359237},
    {Dimension::kSpeed, "m/s", 1.0},
    {Dimension::kAcceleration, "m/s2", 1.0},
    {Dimension::kAcceleration, "m/s^2", 1.0},
    {Dimension::kAngle, "rad", 1.0},
    {Dimension::kAngle, "deg", kPi / 180.0},
    {Dimension::kDimensionless, "1", 1.0},
    {Dimension::kDimensionless, "", 1.0},
};

std::string_view type_name(const toml::node& n) {
  switch (n.type()) {
    case toml::node_type::table: return "a table";
    case toml::node_type::array: return "an array";
    case toml::node_type::string: return "a string";
    case toml::node_type::integer: return "an integer";
    case toml::node_type::floating_point: return "a number";
    case toml::node_type::boolean: return "a boolean";
    default: return "a date or time";
  }
}

}  // namespace

std::string Diagnostic::format() const {
  if (line > 0) return fmt::format("{}:{}:{}: {}", file, line, column, message);
  return fmt::format("{}: {}", file, message);
}

std::string_view dimension_units(Dimension d) {
  switch (d) {
    case Dimension::kCharge: return "\"C\", \"As\", \"Ah\" or \"mAh\"";
    case Dimension::kCapacitance: return "\"F\"";
    case Dimension::kResistance: return "\"ohm\", \"Ω\", \"mohm\" or \"mΩ\"";
    case Dimension::kVoltage: return "\"V\" or \"mV\"";
    case Dimension::kCurrent: return "\"A\" or \"mA\"";
    case Dimension::kPower: return "\"W\" or \"kW\"";
    case Dimension::kEnergy: return "\"J\" or \"Wh\"";
    case Dimension::kTime: return "\"s\", \"ms\", \"min\" or \"h\"";
    case Dimension::kMass: return "\"kg\", \"g\" or \"lb\"";
    case Dimension::kSpeed: return "\"m/s\"";
    case Dimension::kAcceleration: return "\"m/s2\"";
    case Dimension::kAngle: return "\"rad\" or \"deg\"";
    case Dimension::kDimensionless: return "\"1\" (no unit)";
  }
  return "";
}

std::optional<double> to_si(double value, std::string_view unit, Dimension d) {
  for (const auto& u : kUnits) {
    if (u.dimension == d && u.spelling == unit) return value * u.to_si;
  }
  return std::nullopt;
}

TomlReader::TomlReader(std::string path) : path_(std::move(path)) {
  std::ifstream in(path_, std::ios::binary);
  if (!in) {
    error_at_file("cannot open file for reading");
    return;
  }
  std::ostringstream buffer;
  buffer << in.rdbuf();
  try {
    root_ = toml::parse(buffer.str(), path_);
  } catch (const toml::parse_error& e) {
    error(e.source(), excerpt(e.description(), 200));
  }
}

TomlReader::TomlReader(std::string path, std::string_view text) : path_(std::move(path)) {
  try {
    root_ = toml::parse(text, path_);
  } catch (const toml::parse_error& e) {
    error(e.source(), excerpt(e.description(), 200));
  }
}

void TomlReader::error(const toml::source_region& where, std::string message) {
  diagnostics_.push_back({path_, static_cast<std::int64_t>(where.begin.line),
                          static_cast<std::int64_t>(where.begin.column), std::move(message)});
}

void TomlReader::error(const toml::node* where, std::string message) {
  if (where) {
    error(where->source(), std::move(message));
  } else {
    error_at_file(std::move(message));
  }
}

void TomlReader::error_at_file(std::string message) {
  diagnostics_.push_back({path_, 0, 0, std::move(message)});
}

const toml::node* TomlReader::node(const toml::table& parent, std::string_view key) const {
  return parent.get(key);
}

void TomlReader::missing(const toml::table& parent, std::string_view key, std::string_view expected) {
  // A missing key has no position of its own: point at the table that should hold it.
  error(parent.source(), fmt::format("missing key '{}' ({})", key, expected));
}

const toml::table* TomlReader::table(const toml::table& parent, std::string_view key, bool required) {
  const toml::node* n = parent.get(key);
  if (!n) {
    if (required) missing(parent, key, "expected a table");
    return nullptr;
  }
  if (!n->is_table()) {
    error(n, fmt::format("'{}' must be a table, found {}", key, type_name(*n)));
    return nullptr;
  }
  return n->as_table();
}

std::optional<double> TomlReader::number(const toml::table& parent, std::string_view key, bool required) {
  const toml::node* n = parent.get(key);
  if (!n) {
    if (required) missing(parent, key, "expected a number");
    return std::nullopt;
  }
  if (!n->is_number()) {
    error(n, fmt::format("'{}' must be a number, found {}", key, type_name(*n)));
    return std::nullopt;
  }
  const double v = n->is_integer() ? static_cast<double>(n->as_integer()->get()) : n->as_floating_point()->get();
  if (!std::isfinite(v)) {
    error(n, fmt::format("'{}' must be finite", key));
    return std::nullopt;
  }
  return v;
}

std::optional<std::int64_t> TomlReader::integer(const toml::table& parent, std::string_view key, bool required) {
  const toml::node* n = parent.get(key);
  if (!n) {
    if (required) missing(parent, key, "expected an integer");
    return std::nullopt;
  }
  if (!n->is_integer()) {
    error(n, fmt::format("'{}' must be an integer, found {}", key, type_name(*n)));
    return std::nullopt;
  }
  return n->as_integer()->get();
}

std::optional<std::string> TomlReader::string(const toml::table& parent, std::string_view key, bool required) {
  const toml::node* n = parent.get(key);
  if (!n) {
    if (required) missing(parent, key, "expected a string");
    return std::nullopt;
  }
  if (!n->is_string()) {
    error(n, fmt::format("'{}' must be a string, found {}", key, type_name(*n)));
    return std::nullopt;
  }
  return n->as_string()->get();
}

std::optional<bool> TomlReader::boolean(const toml::table& parent, std::string_view key, bool required) {
  const toml::node* n = parent.get(key);
  if (!n) {
    if (required) missing(parent, key, "expected true or false");
    return std::nullopt;
  }
  if (!n->is_boolean()) {
    error(n, fmt::format("'{}' must be true or false, found {}", key, type_name(*n)));
    return std::nullopt;
  }
  return n->as_boolean()->get();
}

std::optional<double> TomlReader::quantity(const toml::table& parent, std::string_view key, Dimension d,
                                           bool required) {
  const toml::node* n = parent.get(key);
  const std::string expected = fmt::format("expected {{ value = <number>, unit = {} }}", dimension_units(d));
  if (!n) {
    if (required) missing(parent, key, expected);
    return std::nullopt;
  }
  if (d == Dimension::kDimensionless && n->is_number()) return number(parent, key, required);
  if (!n->is_table()) {
    error(n, fmt::format("'{}' {}, found {}", key, expected, type_name(*n)));
    return std::nullopt;
  }
  const toml::table& q = *n->as_table();
  for (auto&& [k, v] : q) {
    if (k.str() != "value" && k.str() != "unit") {
      error(k.source(), fmt::format("unknown key '{}' in quantity '{}' (only 'value' and 'unit')", excerpt(k.str()), key));
    }
  }
  const auto value = number(q, "value", true);
  std::optional<std::string> unit;
  if (q.get("unit")) {
    unit = string(q, "unit", true);
  } else if (d == Dimension::kDimensionless) {
    unit = "";
  } else {
    missing(q, "unit", fmt::format("'{}' needs a unit: {}", key, dimension_units(d)));
  }
  if (!value || !unit) return std::nullopt;
  const auto si = to_si(*value, *unit, d);
  if (!si) {
    error(q.get("unit"), fmt::format("'{}': unit \"{}\" is not one of {}", key, excerpt(*unit), dimension_units(d)));
    return std::nullopt;
  }
  if (!std::isfinite(*si)) {  // e.g. 1e308 h: finite as written, infinite in seconds
    error(q.get("value"), fmt::format("'{}' = {} {} is out of range", key, *value, excerpt(*unit)));
    return std::nullopt;
  }
  return si;
}

void TomlReader::check_keys(const toml::table& t, std::initializer_list<std::string_view> allowed,
                            std::string_view where) {
  for (auto&& [k, v] : t) {
    bool known = false;
    for (auto a : allowed) known = known || k.str() == a;
    if (!known) {
      error(k.source(), fmt::format("unknown key '{}' in {} (expected one of: {})", excerpt(k.str()), where,
                                    fmt::join(allowed, ", ")));
    }
  }
}

void TomlReader::throw_if_errors() const {
  if (diagnostics_.empty()) return;
  std::string message;
  for (std::size_t i = 0; i < diagnostics_.size(); ++i) {
    if (i) message += '\n';
    message += diagnostics_[i].format();
  }
  throw InputError(message);
}

}  // namespace hilstand
