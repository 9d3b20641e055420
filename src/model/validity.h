#pragma once
// Whether a parameter set describes a physical battery over SOC 0..1
// (src/model/README.md, "The valid region"): bulk capacitance positive, the
// open-circuit voltage positive and strictly increasing with SOC, the terminal
// voltage non-increasing through a constant-current discharge, the time
// constants and R_self positive. Loading a file checks only what a file can get
// wrong on its own (signs, units); this is what a command checks before it
// models a battery with a set, at the current it will draw.

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "model/battery_model.h"
#include "model/load_profile.h"

namespace hilstand {

enum class ValidityKind {
  kNotFinite,                 // a parameter is NaN or infinite
  kCapacityNotPositive,       // C_max <= 0: SOC is not defined
  kBulkCapacitanceNotPositive,  // C_b <= 0 somewhere in SOC 0..1
  kOcvNotPositive,            // V_b = q_b / C_b <= 0 (q_max - C_max <= 0 at SOC 0)
  kOcvNotIncreasing,          // the open-circuit voltage rises as SOC falls
  kVoltageRisesInDischarge,   // the terminal voltage rises during a constant-current discharge
  kTimeConstantNotPositive,   // R_s, C_s, R_cp or C_cp <= 0 (R_s C_s or R_cp C_cp not positive)
  kSelfDischargeNotPositive,  // R_self <= 0
};

// "bulk capacitance not positive", ...: the kind as text, for messages.
std::string_view to_string(ValidityKind kind);

struct ValidityProblem {
  ValidityKind kind;
  std::string parameter;      // the file's key to change: "q_max", "C_b0..C_b3", "R_s", ...
  std::optional<double> soc;  // where it fails, when it depends on SOC
  std::string detail;         // one sentence, without the file name

  // "not a physical battery (PARAMETER): DETAIL".
  std::string text() const;
};

struct ValidityOptions {
  // The largest discharge current the set will be used at (A, positive). The
  // terminal voltage is simulated through a discharge from SOC 1 to 0 at it.
  // Unset: C_max / 3600 s (1 C).
  std::optional<double> discharge_current_a;
};

// An SOC interval [from, to].
struct SocRange {
  double from = 0;
  double to = 1;
};

struct ValidityReport {
  std::vector<ValidityProblem> problems;
  // The interval ending at SOC 1 over which every SOC-dependent condition holds
  // (0..1 for a valid set); empty when a condition fails at SOC 1 or a
  // condition that does not depend on SOC fails.
  std::optional<SocRange> valid_range;
  double discharge_current_a = 0;  // the current the terminal voltage was checked at

  bool ok() const { return problems.empty(); }
  bool has(ValidityKind kind) const;
  // Every problem, one a line, each "FILE: DETAIL" (FILE omitted when empty),
  // prefixed by `what` (e.g. "pack 2 (with the experiment's q_max)") when given.
  std::string message(const std::string& file, std::string_view what = {}) const;
};

// The checks above on a fine SOC grid (1/1000) and one simulated discharge.
ValidityReport check_validity(const BatteryParams& p, const ValidityOptions& options = {});

// check_validity, and an InputError naming `file` with every problem when the
// set is not valid. `what` says which use of the file it is ("pack 1 with the
// experiment's overrides"), may be empty.
void require_valid(const BatteryParams& p, const std::string& file, const ValidityOptions& options = {},
                   std::string_view what = {});

// The open interval of q_max over which the open-circuit voltage is positive
// and strictly increasing on SOC 0..1, every other parameter held (C_b
// positive assumed): (C_max, C_max + the least C_max·C_b/C_b' - SOC·C_max over
// the SOC where C_b rises). Unset when C_b or C_max is not positive. For the
// fit's bounds and for messages.
struct QMaxBounds {
  double lower_c;
  double upper_c;  // +inf when C_b never rises with SOC
};
std::optional<QMaxBounds> q_max_bounds(const BatteryParams& p);

// The largest discharge current (A, positive) among `current_a`'s finite
// values; unset when none is positive (a rest or a charge only).
std::optional<double> largest_discharge_current_a(const std::vector<double>& current_a);
// The same for a profile: its current, or for a power profile its largest
// power over the lowest open-circuit voltage of `p` above SOC 0.1 (the current
// the power draws near empty).
std::optional<double> largest_discharge_current_a(const LoadProfile& profile, const BatteryParams& p);

}  // namespace hilstand
