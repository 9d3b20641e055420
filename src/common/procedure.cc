#include "common/procedure.h"

#include <fmt/format.h>

#include "common/enum_text.h"

#include <algorithm>
#include <limits>

namespace hilstand {

std::string describe(const StopCondition& c) {
  switch (c.kind) {
    case StopCondition::Kind::kDuration: return fmt::format("duration {:g} s", c.value);
    case StopCondition::Kind::kPackVoltageBelow: return fmt::format("pack voltage <= {:g} V", c.value);
    case StopCondition::Kind::kPackVoltageAbove: return fmt::format("pack voltage >= {:g} V", c.value);
    case StopCondition::Kind::kStringVoltageBelow: return fmt::format("string voltage <= {:g} V", c.value);
    case StopCondition::Kind::kStringVoltageAbove: return fmt::format("string voltage >= {:g} V", c.value);
    case StopCondition::Kind::kCharge: return fmt::format("charge {:g} Ah", c.value / 3600.0);
  }
  return "?";
}

namespace {

constexpr EnumText<ProcedureStep::Kind> kStepKinds[] = {
    {ProcedureStep::Kind::kRest, "rest"},     {ProcedureStep::Kind::kCurrent, "current"},
    {ProcedureStep::Kind::kPower, "power"},   {ProcedureStep::Kind::kPulses, "pulses"},
    {ProcedureStep::Kind::kProfile, "profile"},
};
constexpr auto kAllStepKinds = values_of(kStepKinds);

}  // namespace

std::string_view to_string(ProcedureStep::Kind k) { return text_of(kStepKinds, k); }
std::optional<ProcedureStep::Kind> parse_step_kind(std::string_view text) { return value_of(kStepKinds, text); }
std::span<const ProcedureStep::Kind> all_step_kinds() { return kAllStepKinds; }

double step_bound_s(const ProcedureStep& s) {
  double bound = std::numeric_limits<double>::infinity();
  for (const auto& c : s.until) {
    if (c.kind == StopCondition::Kind::kDuration) bound = std::min(bound, c.value);
  }
  if (s.kind == ProcedureStep::Kind::kPulses) bound = std::min(bound, s.count * (s.high_s + s.low_s));
  if (s.kind == ProcedureStep::Kind::kProfile && !s.profile_time_s.empty()) bound = std::min(bound, s.profile_time_s.back());
  return bound;
}

double procedure_bound_s(const Procedure& p) {
  double total = 0;
  for (const auto& s : p.steps) total += step_bound_s(s);
  return total;
}

}  // namespace hilstand
