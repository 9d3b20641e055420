#include "maccor/shadow.h"

#include <fmt/format.h>

#include <cmath>

#include "maccor/procedure_check.h"

namespace hilstand::maccor {
namespace {

constexpr int kMostStepsWithoutTime = 10000;  // Do/Loop/AdvCycle steps followed in one change

bool takes_time(StepType t) {
  return t != StepType::kDo && t != StepType::kLoop && t != StepType::kAdvanceCycle;
}

bool at_most(Operator op) { return op == Operator::kLessOrEqual || op == Operator::kLess; }
bool at_least(Operator op) { return op == Operator::kGreaterOrEqual || op == Operator::kGreater; }

}  // namespace

std::string_view to_string(DisagreementKind k) {
  switch (k) {
    case DisagreementKind::kNoEndCouldHaveFired: return "no_end_could_have_fired";
    case DisagreementKind::kWrongNextStep: return "wrong_next_step";
    case DisagreementKind::kOverranEnd: return "overran_end";
  }
  return "";
}

ProcedureShadow::ProcedureShadow(const ProcedureFile& p, ShadowOptions options)
    : p_(p), o_(options), passes_(4, 0) {
  step_ = timed_step_from(1, passes_);
}

double ProcedureShadow::amps(const Amount& a) const { return a.c_rate ? a.value * o_.capacity_ah : a.value; }

int ProcedureShadow::timed_step_from(int n, std::vector<int>& passes) const {
  for (int k = 0; k < kMostStepsWithoutTime; ++k) {
    if (n < 1 || n > static_cast<int>(p_.steps.size())) return 0;
    const Step& s = p_.steps[static_cast<std::size_t>(n - 1)];
    if (takes_time(s.type)) return n;  // an End too: the cycler reports it as its last step
    if (s.type == StepType::kDo) {
      passes[static_cast<std::size_t>(s.level)] = 0;
      ++n;
    } else if (s.type == StepType::kAdvanceCycle) {
      ++n;
    } else {  // a Loop: its count, else back to the step after its Do
      int& done = passes[static_cast<std::size_t>(s.level)];
      ++done;
      int next = 0;
      for (const EndEntry& e : s.ends) {
        if (e.type == EndType::kLoopCount && done >= static_cast<int>(e.value.value)) next = e.goto_step;
      }
      if (next) {
        done = 0;
        n = next;
        continue;
      }
      for (int d = n - 1; d >= 1 && !next; --d) {
        const Step& o = p_.steps[static_cast<std::size_t>(d - 1)];
        if (o.type == StepType::kDo && o.level == s.level) next = d + 1;
      }
      if (!next) return 0;
      n = next;
    }
  }
  return 0;
}

bool ProcedureShadow::could_have_fired(const EndEntry& e, const CyclerReading& last, double gap_s) const {
  const double v = e.type == EndType::kCurrent || e.type == EndType::kCapacity ? amps(e.value) : e.value.value;
  if (e.value.c_rate && o_.capacity_ah <= 0) return true;  // no capacity: cannot tell
  const double dt = gap_s + o_.time_tolerance_s;
  auto near = [&](double x, double tol) {
    if (at_most(e.op)) return x <= v + tol;
    if (at_least(e.op)) return x >= v - tol;
    return std::abs(x - v) <= tol;
  };
  switch (e.type) {
    case EndType::kStepTime: return at_most(e.op) || last.step_time_s + dt >= v;
    case EndType::kTestTime: return at_most(e.op) || last.test_time_s + dt >= v;
    case EndType::kVoltage: return near(last.voltage_v, o_.voltage_tolerance_v);
    case EndType::kCurrent: return near(std::abs(last.current_a), o_.current_tolerance_a);
    case EndType::kCapacity:
      return at_most(e.op) || last.capacity_ah + (std::abs(last.current_a) + o_.current_tolerance_a) * dt / 3600.0 >= v;
    case EndType::kLoopCount: return false;
    default: return true;  // power, resistance, energy, dV/dt: not followed closely enough to tell
  }
}

bool ProcedureShadow::holds_clearly(const EndEntry& e, const CyclerReading& r) const {
  if (e.value.c_rate && o_.capacity_ah <= 0) return false;
  const double v = e.type == EndType::kCurrent || e.type == EndType::kCapacity ? amps(e.value) : e.value.value;
  auto beyond = [&](double x, double tol) {
    if (at_most(e.op)) return x <= v - tol;
    if (at_least(e.op)) return x >= v + tol;
    return false;  // "=" on a measurement: crossed, which two readings cannot tell from noise
  };
  switch (e.type) {
    case EndType::kStepTime: return !at_most(e.op) && r.step_time_s >= v + o_.time_tolerance_s;
    case EndType::kTestTime: return !at_most(e.op) && r.test_time_s >= v + o_.time_tolerance_s;
    case EndType::kVoltage: return beyond(r.voltage_v, o_.voltage_tolerance_v);
    case EndType::kCurrent:
      // Not at a step's first readings: a cycler takes a moment to reach its current.
      return r.step_time_s > o_.time_tolerance_s && beyond(std::abs(r.current_a), o_.current_tolerance_a);
    default: return false;
  }
}

std::vector<Disagreement> ProcedureShadow::observe(const CyclerReading& r) {
  std::vector<Disagreement> out;
  if (!last_) {
    if (r.step != step_) {
      out.push_back({DisagreementKind::kWrongNextStep, r.test_time_s, step_, r.step,
                     fmt::format("the cycler began at step {}, the procedure begins at step {}", r.step, step_)});
      step_ = r.step;
    }
    last_ = r;
    return out;
  }
  if (step_ < 1 || step_ > static_cast<int>(p_.steps.size())) {
    step_ = r.step;
    last_ = r;
    return out;
  }
  const Step& s = p_.steps[static_cast<std::size_t>(step_ - 1)];
  if (r.step == step_) {
    const EndEntry* held = nullptr;
    for (const EndEntry& e : s.ends) {
      if (!held && holds_clearly(e, r)) held = &e;
    }
    overrun_readings_ = held ? overrun_readings_ + 1 : 0;
    if (held && overrun_readings_ >= 2 && !overrun_reported_) {
      overrun_reported_ = true;
      out.push_back({DisagreementKind::kOverranEnd, r.test_time_s, step_, 0,
                     fmt::format("step {} ({}) went on past its end '{}': at {:.1f} s ({:.1f} s into the step) the "
                                 "cycler reads {:.4g} V, {:.4g} A, and is still in the step",
                                 step_, describe_action(s), describe_end(*held), r.test_time_s, r.step_time_s,
                                 r.voltage_v, r.current_a)});
    }
    last_ = r;
    return out;
  }
  // The step changed between the last reading and this one.
  const double gap = r.test_time_s - last_->test_time_s;
  bool any_could = false, matched = false;
  last_step_end_.clear();
  std::string could;  // the ends that could have fired and where they lead
  for (const EndEntry& e : s.ends) {
    if (!could_have_fired(e, *last_, gap)) continue;
    any_could = true;
    std::vector<int> passes = passes_;
    const int leads_to = timed_step_from(e.goto_step, passes);
    if (leads_to == r.step) {
      passes_ = std::move(passes);
      matched = true;
      last_step_end_ = describe_end(e);
      break;
    }
    could += fmt::format("{}'{}' (to step {})", could.empty() ? "" : ", ", describe_end(e), leads_to);
  }
  if (!matched) {
    const std::string seen = fmt::format("{:.4g} V, {:.4g} A, {:.1f} s into the step", last_->voltage_v,
                                         last_->current_a, last_->step_time_s);
    out.push_back(any_could
                      ? Disagreement{DisagreementKind::kWrongNextStep, r.test_time_s, step_, r.step,
                                     fmt::format("step {} ended at {:.1f} s and the cycler went to step {}; the ends "
                                                 "that could have fired lead elsewhere: {}",
                                                 step_, r.test_time_s, r.step, could)}
                      : Disagreement{DisagreementKind::kNoEndCouldHaveFired, r.test_time_s, step_, r.step,
                                     fmt::format("step {} ({}) ended at {:.1f} s and the cycler went to step {}, but "
                                                 "none of its end entries could have fired on the last reading "
                                                 "({})",
                                                 step_, describe_action(s), r.test_time_s, r.step, seen)});
  }
  step_ = r.step;
  last_ = r;
  overrun_readings_ = 0;
  overrun_reported_ = false;
  return out;
}

}  // namespace hilstand::maccor
