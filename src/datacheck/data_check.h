#pragma once
// Recorded data checked against the pack it is used with: a file whose
// numbers cannot come from that battery (a column in mV read as V, mA as A,
// hours or minutes read as seconds, discharge recorded with the other sign)
// is refused with the likely cause and the option that would read it right,
// instead of giving an SOC of 3e9 with exit 0. README.md beside this file says
// what is checked and with which tolerances.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "data/recording.h"
#include "model/battery_model.h"

namespace hilstand::datacheck {

enum class FindingKind {
  kVoltageRange,   // voltages outside the pack's open-circuit range, widened by the largest I*R
  kCurrentLimit,   // a current beyond 20 C
  kCurrentSign,    // discharge recorded with the other sign: the voltage rises while "discharging"
  kChargeBalance,  // the charge the file moves does not match the change of SOC its voltage shows
  kChargeRange,    // the file moves more charge than the pack holds
  kSocRange,       // an SOC estimate left -0.05..1.05
};
std::string_view to_string(FindingKind k);

// What would read the file right: a column in another unit, or the other sign
// convention. The option text is `option`; role/unit are for callers and tests.
struct Fix {
  enum class What { kUnit, kDischargeNegative, kDischargePositive };
  What what = What::kUnit;
  data::Role role = data::Role::kTime;
  int pack = 0;
  std::string column;
  std::string unit;    // for kUnit: "mV", "h", ...
  std::string option;  // "--columns voltage=Voltage(V):mV", "--discharge-negative"
};

struct Finding {
  FindingKind kind = FindingKind::kVoltageRange;
  std::string detail;      // the figures and the likely cause
  std::optional<Fix> fix;  // none when no unit or sign would explain it
  std::int64_t line = 0;   // the first row concerned; 0 for the file as a whole
};

// Which of the file's series the command uses.
enum class Use {
  kVoltage,       // estimate, fit: the voltage column, else the one pack's
  kPackVoltages,  // prognose, inspect: each pack's voltage, else the voltage column as one pack
  kProfile,       // simulate --profile: the current (or power) drives the model, may run past the pack's
                  // charge; voltages, where the file has them, only tell the units
};

inline constexpr double kCurrentLimitC = 20;     // |I| <= 20 C, C the usable capacity in Ah per hour
inline constexpr double kSocLow = -0.05, kSocHigh = 1.05;

// Every finding about `r` read against one pack of parameters `p`; empty when
// the file fits. A check whose quantity already failed is not repeated on it
// (a voltage in mV does not also fail the charge balance).
std::vector<Finding> check_recording(const data::Recording& r, const BatteryParams& p, Use use);

// An SOC estimate outside kSocLow..kSocHigh at `time_s` (the file's `line`).
std::optional<Finding> check_soc_estimate(double soc, double time_s, std::int64_t line);

// One message of every finding, each with its fix: what InputError carries.
std::string describe(const std::vector<Finding>& findings, const std::string& battery_path);

// Throws InputError naming the file (and the first finding's line) when there
// is any finding.
void refuse_if_any(const std::vector<Finding>& findings, const std::string& data_path,
                   const std::string& battery_path);

}  // namespace hilstand::datacheck
