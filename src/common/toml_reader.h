#pragma once
// Reading hilstand's TOML files (battery parameters, flight plans, rigs,
// experiments) with every problem collected and reported at once, each with the
// file, line and column, and quantities carried with their units.

#include <toml++/toml.h>

#include <cstdint>
#include <initializer_list>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

namespace hilstand {

struct Diagnostic {
  std::string file;
  std::int64_t line = 0;
  std::int64_t column = 0;
  std::string message;

  std::string format() const;  // "file:line:column: message"
};

// The physical dimension a quantity must have. Each accepts a few unit spellings,
// converted to SI on reading (e.g. "Ah" to coulombs, "mohm" to ohms, "deg" to rad).
enum class Dimension {
  kCharge,       // C, As, Ah, mAh
  kCapacitance,  // F
  kResistance,   // ohm, Ω, mohm, mΩ
  kVoltage,      // V, mV
  kCurrent,      // A, mA
  kPower,        // W, kW
  kEnergy,       // J, Wh
  kTime,         // s, ms, min, h
  kMass,         // kg, g, lb
  kSpeed,        // m/s
  kAcceleration, // m/s2, m/s^2
  kAngle,        // rad, deg
  kDimensionless // "1" or ""
};
std::string_view dimension_units(Dimension d);  // "C, As, Ah, mAh", for messages

// The SI value of `value` in `unit`, or nullopt when the unit does not fit `d`.
std::optional<double> to_si(double value, std::string_view unit, Dimension d);

class TomlReader {
 public:
  // Parses the file; a syntax error becomes a diagnostic, and ok() is false.
  explicit TomlReader(std::string path);
  // Parses text already in memory (tests, embedded files); `path` is for messages.
  TomlReader(std::string path, std::string_view text);

  const std::string& path() const { return path_; }
  const toml::table& root() const { return root_; }
  bool ok() const { return diagnostics_.empty(); }
  const std::vector<Diagnostic>& diagnostics() const { return diagnostics_; }

  void error(const toml::source_region& where, std::string message);
  void error(const toml::node* where, std::string message);
  void error_at_file(std::string message);

  // Sub-table `key` of `parent`; reports a missing or mistyped one when required.
  const toml::table* table(const toml::table& parent, std::string_view key, bool required = true);
  // A number (integer or float) that must be finite.
  std::optional<double> number(const toml::table& parent, std::string_view key, bool required = true);
  std::optional<std::int64_t> integer(const toml::table& parent, std::string_view key, bool required = true);
  std::optional<std::string> string(const toml::table& parent, std::string_view key, bool required = true);
  std::optional<bool> boolean(const toml::table& parent, std::string_view key, bool required = true);
  // A quantity written `{ value = 7856.3, unit = "C" }`, or a bare number when
  // `bare_unit` is given (then taken in that unit). Returned in SI units.
  std::optional<double> quantity(const toml::table& parent, std::string_view key, Dimension d,
                                 bool required = true);

  // Reports every key of `t` that is not in `allowed`.
  void check_keys(const toml::table& t, std::initializer_list<std::string_view> allowed,
                  std::string_view where);

  // The description of where `parent[key]` is, for messages about its value.
  const toml::node* node(const toml::table& parent, std::string_view key) const;

  // Throws InputError listing every diagnostic, if there are any.
  void throw_if_errors() const;

 private:
  void missing(const toml::table& parent, std::string_view key, std::string_view expected);

  std::string path_;
  toml::table root_;
  std::vector<Diagnostic> diagnostics_;
};

}  // namespace hilstand
