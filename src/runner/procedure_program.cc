#include "runner/procedure_program.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

namespace hilstand {
namespace {

// Run times are sums of 0.1 s ticks: compare them with a little slack.
constexpr double kTimeSlackS = 1e-6;

}  // namespace

ProcedureProgram::ProcedureProgram(const Procedure& procedure, std::size_t packs, double fallback_string_v)
    : procedure_(procedure),
      packs_(packs),
      fallback_string_v_(fallback_string_v),
      loop_entered_(procedure.loops.size(), false),
      loop_start_s_(procedure.loops.size(), 0.0),
      loop_charge_c_(procedure.loops.size(), 0.0) {
  if (!done()) begin(0, 0.0);
}

void ProcedureProgram::begin(std::size_t index, double time_s) {
  index_ = index;
  if (done()) return;
  step_start_s_ = time_s;
  step_charge_c_ = 0;
  ++played_;
  begun_.push_back(index);
  for (std::size_t loop : procedure_.steps[index].loops) {
    if (loop_entered_[loop]) continue;
    loop_entered_[loop] = true;
    loop_start_s_[loop] = time_s;
    loop_charge_c_[loop] = 0;
  }
}

double ProcedureProgram::setpoint_a(double time_s, double string_voltage_v) const {
  if (done()) return 0.0;
  const ProcedureStep& s = procedure_.steps[index_];
  const double elapsed_s = time_s - step_start_s_;
  switch (s.kind) {
    case ProcedureStep::Kind::kRest: return 0.0;
    case ProcedureStep::Kind::kCurrent: return s.current_a;
    case ProcedureStep::Kind::kPower: {
      const double v = std::isfinite(string_voltage_v) && string_voltage_v > 0 ? string_voltage_v : fallback_string_v_;
      return s.power_w / v;
    }
    case ProcedureStep::Kind::kPulses: {
      const double period_s = s.high_s + s.low_s;
      const double phase_s = std::fmod(elapsed_s + kTimeSlackS, period_s);
      return phase_s < s.high_s ? s.high_a : s.low_a;
    }
    case ProcedureStep::Kind::kProfile: {
      // Zero-order hold: the last sample at or before the step's elapsed time.
      const auto it = std::upper_bound(s.profile_time_s.begin(), s.profile_time_s.end(), elapsed_s + kTimeSlackS);
      const std::size_t k = it == s.profile_time_s.begin() ? 0 : static_cast<std::size_t>(it - s.profile_time_s.begin()) - 1;
      return s.profile_current_a[k];
    }
  }
  return 0.0;
}

bool ProcedureProgram::met(const StopCondition& c, const SampleRow& s, double elapsed_s, double charge_c) const {
  const std::size_t packs = std::min(packs_, s.pack_voltage_v.size());
  auto any_pack = [&](auto pred) {
    for (std::size_t k = 0; k < packs; ++k) {
      if (std::isfinite(s.pack_voltage_v[k]) && pred(s.pack_voltage_v[k])) return true;
    }
    return false;
  };
  switch (c.kind) {
    case StopCondition::Kind::kDuration: return elapsed_s + kTimeSlackS >= c.value;
    case StopCondition::Kind::kPackVoltageBelow: return any_pack([&](double v) { return v <= c.value; });
    case StopCondition::Kind::kPackVoltageAbove: return any_pack([&](double v) { return v >= c.value; });
    case StopCondition::Kind::kStringVoltageBelow: return std::isfinite(s.string_voltage_v) && s.string_voltage_v <= c.value;
    case StopCondition::Kind::kStringVoltageAbove: return std::isfinite(s.string_voltage_v) && s.string_voltage_v >= c.value;
    case StopCondition::Kind::kCharge: return std::abs(charge_c) >= c.value;
  }
  return false;
}

std::optional<ProcedureProgram::Ending> ProcedureProgram::ending(const SampleRow& s) const {
  const ProcedureStep& step = procedure_.steps[index_];
  const double elapsed_s = s.time_s - step_start_s_;
  // A loop's condition ends the whole loop, outermost first: it covers the inner ones.
  for (std::size_t loop : step.loops) {
    const ProcedureLoop& l = procedure_.loops[loop];
    for (const auto& c : l.until) {
      if (met(c, s, s.time_s - loop_start_s_[loop], loop_charge_c_[loop])) {
        return Ending{fmt::format("loop '{}' ended: {}", l.name, describe(c)), l.end_step};
      }
    }
  }
  if (step.kind == ProcedureStep::Kind::kPulses && elapsed_s + kTimeSlackS >= step.count * (step.high_s + step.low_s)) {
    return Ending{fmt::format("{} pulses done", step.count), index_ + 1};
  }
  if (step.kind == ProcedureStep::Kind::kProfile && elapsed_s + kTimeSlackS >= step.profile_time_s.back()) {
    return Ending{"profile done", index_ + 1};
  }
  for (const auto& c : step.until) {
    if (met(c, s, elapsed_s, step_charge_c_)) return Ending{describe(c), index_ + 1};
  }
  return std::nullopt;
}

StepRow ProcedureProgram::row(double ended_s, std::string reason) const {
  const ProcedureStep& step = procedure_.steps[index_];
  StepRow r;
  r.index = played_;
  r.name = step.name;
  r.kind = step.kind;
  r.started_s = step_start_s_;
  r.ended_s = ended_s;
  r.end_reason = std::move(reason);
  r.charge_c = step_charge_c_;
  return r;
}

void ProcedureProgram::end(double time_s, std::string reason, std::size_t next) {
  ended_.push_back(row(time_s, std::move(reason)));
  begin(next, time_s);
}

void ProcedureProgram::observe(const SampleRow& s) {
  if (done()) return;
  // The sample's current flowed over the interval that ends at its time.
  const double dt_s = std::max(0.0, s.time_s - last_time_s_);
  last_time_s_ = s.time_s;
  const double dq_c = std::isfinite(s.battery_current_a) ? s.battery_current_a * dt_s : 0.0;
  step_charge_c_ += dq_c;
  for (std::size_t loop : procedure_.steps[index_].loops) loop_charge_c_[loop] += dq_c;
  if (auto e = ending(s)) end(s.time_s, std::move(e->reason), e->next);
}

std::vector<StepRow> ProcedureProgram::take_ended() {
  std::vector<StepRow> out;
  out.swap(ended_);
  return out;
}

std::vector<std::size_t> ProcedureProgram::take_begun() {
  std::vector<std::size_t> out;
  out.swap(begun_);
  return out;
}

std::optional<StepRow> ProcedureProgram::close(double time_s, const std::string& why) {
  if (done()) return std::nullopt;
  StepRow r = row(std::max({time_s, last_time_s_, step_start_s_}), "run ended: " + why);
  index_ = procedure_.steps.size();
  return r;
}

}  // namespace hilstand
