#include "maccor/execution.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <stdexcept>

#include "maccor/procedure_check.h"

namespace hilstand::maccor {
namespace {

constexpr int kBisections = 40;

bool takes_time(const Step& s) {
  return s.type == StepType::kRest || s.type == StepType::kCharge || s.type == StepType::kDischarge;
}

// +1 for a discharge, -1 for a charge, 0 for a rest.
double direction(const Step& s) {
  return s.type == StepType::kDischarge ? 1.0 : s.type == StepType::kCharge ? -1.0 : 0.0;
}

// What the end entries and reports look at, after a tick.
struct Reading {
  double step_time_s = 0, test_time_s = 0;
  double voltage_v = 0, current_a = 0;
  double charge_ah = 0, energy_wh = 0;  // since the step began, discharge positive
  double dv_dt = 0;                     // over the last tick, V/s
};

class Executor {
 public:
  Executor(const ProcedureFile& p, Cell& cell, const ExecutionOptions& o) : p_(p), cell_(cell), o_(o) {
    ran_.assign(p.steps.size(), false);
    for (const Step& s : p.steps) fired_.emplace_back(s.ends.size(), false);
    max_current_a_ = o.max_current_a > 0 ? o.max_current_a : 2.0 * o.capacity_ah;
  }

  Execution run();

 private:
  double amps(const Amount& a) const { return a.c_rate ? a.value * o_.capacity_ah : a.value; }
  // The current that makes the voltage after the tick `target`, within
  // [lo, hi]; the voltage after a tick falls as the current rises.
  double solve(double target, double lo, double hi) const;
  double set_current(const Step& s) const;
  bool holds(const EndEntry& e, double now, double before) const;
  std::optional<std::size_t> fired_end(const Step& s, const Reading& r, const Reading& before) const;
  bool report_due(const Step& s, const Reading& r, const RecordRow& last) const;
  void record(const Step& s, const Reading& r);
  // Runs a step that takes time; returns the step to go to (0: stop).
  int run_timed(const Step& s);
  // Do, Loop, AdvCycle: the step to go to.
  int pass(const Step& s);

  const ProcedureFile& p_;
  Cell& cell_;
  const ExecutionOptions& o_;
  Execution out_;
  double t_ = 0;
  int cycle_ = 0;
  double max_current_a_ = 0;
  std::map<int, int> passes_;  // loop level -> passes completed
  std::vector<bool> ran_;
  std::vector<std::vector<bool>> fired_;
};

double Executor::solve(double target, double lo, double hi) const {
  if (cell_.voltage_after(lo, o_.dt_s) <= target) return lo;
  if (cell_.voltage_after(hi, o_.dt_s) >= target) return hi;
  for (int k = 0; k < kBisections; ++k) {
    const double mid = 0.5 * (lo + hi);
    (cell_.voltage_after(mid, o_.dt_s) > target ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

double Executor::set_current(const Step& s) const {
  const double dir = direction(s);
  if (dir == 0) return 0;
  const double v = cell_.voltage();
  double i = 0;
  switch (s.mode) {
    case StepMode::kCurrent: i = dir * amps(*s.value); break;
    case StepMode::kPower: i = dir * s.value->value / std::max(v, 1e-3); break;
    case StepMode::kResistance: i = v / s.value->value; break;
    case StepMode::kVoltage: {
      const double limit = s.current_limit ? amps(*s.current_limit) : max_current_a_;
      return dir > 0 ? solve(s.value->value, 0, limit) : solve(s.value->value, -limit, 0);
    }
    case StepMode::kNone: return 0;
  }
  if (s.current_limit) i = std::clamp(i, -amps(*s.current_limit), amps(*s.current_limit));
  if (s.voltage_limit) {
    // CC-CV: the set current until the voltage would pass the limit, then the
    // current that holds it there.
    const double limit = s.voltage_limit->value;
    const double after = cell_.voltage_after(i, o_.dt_s);
    if (dir > 0 && after < limit) i = solve(limit, 0, i);
    if (dir < 0 && after > limit) i = solve(limit, i, 0);
  }
  return i;
}

bool Executor::holds(const EndEntry& e, double now, double before) const {
  const double v = e.type == EndType::kCurrent || e.type == EndType::kCapacity ? amps(e.value) : e.value.value;
  switch (e.op) {
    case Operator::kLessOrEqual: return now <= v;
    case Operator::kGreaterOrEqual: return now >= v;
    case Operator::kLess: return now < v;
    case Operator::kGreater: return now > v;
    case Operator::kEqual:
      // Times, charge and energy only grow: reached. Others: reached or crossed in the last tick.
      if (e.type == EndType::kStepTime || e.type == EndType::kTestTime || e.type == EndType::kCapacity ||
          e.type == EndType::kEnergy) {
        return now >= v - 1e-9;
      }
      return now == v || (before - v) * (now - v) < 0;
  }
  return false;
}

std::optional<std::size_t> Executor::fired_end(const Step& s, const Reading& r, const Reading& before) const {
  for (std::size_t k = 0; k < s.ends.size(); ++k) {
    const EndEntry& e = s.ends[k];
    auto value = [&](const Reading& x) {
      switch (e.type) {
        case EndType::kStepTime: return x.step_time_s;
        case EndType::kTestTime: return x.test_time_s;
        case EndType::kVoltage: return x.voltage_v;
        case EndType::kCurrent: return std::abs(x.current_a);
        case EndType::kPower: return std::abs(x.current_a * x.voltage_v);
        case EndType::kResistance: return x.current_a == 0 ? std::numeric_limits<double>::infinity()
                                                           : std::abs(x.voltage_v / x.current_a);
        case EndType::kCapacity: return std::abs(x.charge_ah);
        case EndType::kEnergy: return std::abs(x.energy_wh);
        case EndType::kDvDt: return std::abs(x.dv_dt);
        case EndType::kLoopCount: return 0.0;
      }
      return 0.0;
    };
    if (e.type != EndType::kLoopCount && holds(e, value(r), value(before))) return k;
  }
  return std::nullopt;
}

bool Executor::report_due(const Step& s, const Reading& r, const RecordRow& last) const {
  for (const ReportEntry& e : s.reports) {
    const double interval = e.type == ReportType::kCurrent && e.value.c_rate ? amps(e.value) : e.value.value;
    double moved = 0;
    switch (e.type) {
      case ReportType::kStepTime: moved = r.step_time_s - last.step_time_s; break;
      case ReportType::kTestTime: moved = r.test_time_s - last.test_time_s; break;
      case ReportType::kVoltage: moved = std::abs(r.voltage_v - last.voltage_v); break;
      case ReportType::kCurrent: moved = std::abs(r.current_a - last.current_a); break;
      case ReportType::kPower: moved = std::abs(r.current_a * r.voltage_v - last.current_a * last.voltage_v); break;
      case ReportType::kCapacity: moved = std::abs(r.charge_ah - last.charge_ah); break;
      case ReportType::kEnergy: moved = std::abs(r.energy_wh - last.energy_wh); break;
    }
    if (moved >= interval - 1e-9) return true;
  }
  return false;
}

void Executor::record(const Step& s, const Reading& r) {
  out_.records.push_back({r.test_time_s, r.step_time_s, s.number, cycle_, r.current_a, r.voltage_v, r.charge_ah,
                          r.energy_wh});
}

int Executor::run_timed(const Step& s) {
  ExecutedStep done;
  done.step = s.number;
  done.cycle = cycle_;
  done.start_s = t_;
  Reading r;
  r.test_time_s = t_;
  r.voltage_v = cell_.voltage();
  record(s, r);
  int next = 0;
  while (true) {
    if (t_ >= o_.max_test_time_s) {
      out_.stopped = fmt::format("stopped at the test time limit ({} s) in step {}", o_.max_test_time_s, s.number);
      done.ended_by = "the test time limit";
      break;
    }
    const Reading before = r;
    const double i = set_current(s);
    cell_.advance(i, o_.dt_s);
    t_ += o_.dt_s;
    r.step_time_s += o_.dt_s;
    r.test_time_s = t_;
    r.current_a = i;
    r.voltage_v = cell_.voltage();
    r.charge_ah += i * o_.dt_s / 3600.0;
    r.energy_wh += i * r.voltage_v * o_.dt_s / 3600.0;
    r.dv_dt = (r.voltage_v - before.voltage_v) / o_.dt_s;
    const double soc = cell_.soc();
    if (!std::isfinite(r.voltage_v) || soc < -0.05 || soc > 1.05) {
      out_.stopped = fmt::format("stopped in step {} at {} s: the cell left the model's range (SOC {:.3f}, {:.4g} V); "
                                 "no end entry of the step fired before it",
                                 s.number, t_, soc, r.voltage_v);
      done.ended_by = "the cell left the model's range";
      break;
    }
    if (const auto k = fired_end(s, r, before)) {
      fired_[static_cast<std::size_t>(s.number - 1)][*k] = true;
      done.ended_by = describe_end(s.ends[*k]);
      next = s.ends[*k].goto_step;
      break;
    }
    if (report_due(s, r, out_.records.back())) record(s, r);
  }
  if (out_.records.back().test_time_s != r.test_time_s || out_.records.back().step != s.number) record(s, r);
  done.end_s = t_;
  done.next_step = next;
  done.charge_ah = r.charge_ah;
  done.energy_wh = r.energy_wh;
  done.end_voltage_v = r.voltage_v;
  done.end_soc = cell_.soc();
  out_.steps.push_back(done);
  return next;
}

int Executor::pass(const Step& s) {
  switch (s.type) {
    case StepType::kDo:
      passes_[s.level] = 0;
      return s.number + 1;
    case StepType::kAdvanceCycle:
      ++cycle_;
      return s.number + 1;
    case StepType::kLoop: {
      const int done = ++passes_[s.level];
      for (std::size_t k = 0; k < s.ends.size(); ++k) {
        const EndEntry& e = s.ends[k];
        if (e.type == EndType::kLoopCount && done >= static_cast<int>(e.value.value)) {
          fired_[static_cast<std::size_t>(s.number - 1)][k] = true;
          passes_.erase(s.level);
          return e.goto_step;
        }
      }
      // Again from the step after this loop's Do.
      for (int n = s.number - 1; n >= 1; --n) {
        const Step& d = p_.steps[static_cast<std::size_t>(n - 1)];
        if (d.type == StepType::kDo && d.level == s.level) return n + 1;
      }
      out_.stopped = fmt::format("stopped at step {}: Loop {} has no Do {} before it", s.number, s.level, s.level);
      return 0;
    }
    default: return s.number + 1;
  }
}

Execution Executor::run() {
  int n = p_.steps.empty() ? 0 : 1;
  std::size_t transitions = 0;
  while (n != 0) {
    if (n < 1 || n > static_cast<int>(p_.steps.size())) {
      out_.stopped = fmt::format("stopped: the procedure went to step {}, which it does not have", n);
      break;
    }
    if (++transitions > o_.max_transitions) {
      out_.stopped = fmt::format("stopped after {} steps entered, at step {} (a loop of steps that take no time?)",
                                 o_.max_transitions, n);
      break;
    }
    const Step& s = p_.steps[static_cast<std::size_t>(n - 1)];
    ran_[static_cast<std::size_t>(n - 1)] = true;
    if (s.type == StepType::kEnd) {
      out_.reached_end = true;
      break;
    }
    n = takes_time(s) ? run_timed(s) : pass(s);
    if (n == 0 && out_.stopped.empty()) out_.stopped = "stopped: a step ended with nowhere to go";
  }
  out_.duration_s = t_;
  out_.final_soc = cell_.soc();
  for (std::size_t i = 0; i < p_.steps.size(); ++i) {
    if (!ran_[i]) {
      out_.never_ran.push_back(static_cast<int>(i) + 1);
      continue;
    }
    for (std::size_t k = 0; k < fired_[i].size(); ++k) {
      if (!fired_[i][k]) out_.ends_never_fired.push_back({static_cast<int>(i) + 1, k});
    }
  }
  return std::move(out_);
}

}  // namespace

std::vector<std::string> unsupported(const ProcedureFile& p, const ExecutionOptions& options) {
  std::vector<std::string> out;
  auto c_rate = [&](const std::optional<Amount>& a) { return a && a->c_rate; };
  for (const Step& s : p.steps) {
    if (s.type == StepType::kChargeFunction || s.type == StepType::kDischargeFunction) {
      out.push_back(fmt::format("step {} ({}): a formula step is not executed (its value '{}' is the tester's own "
                                "expression language)",
                                s.number, to_string(s.type), s.formula));
    } else if (s.type == StepType::kFastWave) {
      out.push_back(fmt::format("step {}: a FastWave step is not executed yet (play the waveform {} with "
                                "`hilstand simulate --profile FILE.MWF`)",
                                s.number, s.waveform));
    } else if (s.type == StepType::kCharge && s.mode == StepMode::kResistance) {
      out.push_back(fmt::format("step {}: a charge through a resistance cannot be executed", s.number));
    }
    bool needs_capacity = c_rate(s.value) || c_rate(s.current_limit);
    for (const EndEntry& e : s.ends) needs_capacity = needs_capacity || e.value.c_rate;
    for (const ReportEntry& e : s.reports) needs_capacity = needs_capacity || e.value.c_rate;
    if (s.mode == StepMode::kVoltage && !s.current_limit && options.max_current_a <= 0) needs_capacity = true;
    if (needs_capacity && options.capacity_ah <= 0) {
      out.push_back(fmt::format("step {}: its C-rates (or its voltage hold with no current limit, 2C) need the "
                                "cell's capacity",
                                s.number));
    }
  }
  return out;
}

Execution execute(const ProcedureFile& p, Cell& cell, const ExecutionOptions& options) {
  const std::vector<std::string> refused = unsupported(p, options);
  if (!refused.empty()) throw std::invalid_argument(refused.front());
  if (!(options.dt_s > 0)) throw std::invalid_argument("the time step must be positive");
  return Executor(p, cell, options).run();
}

}  // namespace hilstand::maccor
