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

}  // namespace

class ProcedureRun::Impl {
 public:
  Impl(const ProcedureFile& p, const ExecutionOptions& o, double voltage_v) : p_(p), o_(o), last_voltage_v_(voltage_v) {
    ran_.assign(p.steps.size(), false);
    for (const Step& s : p.steps) fired_.emplace_back(s.ends.size(), false);
    max_current_a_ = o.max_current_a > 0 ? o.max_current_a : 2.0 * o.capacity_ah;
    enter(p.steps.empty() ? 0 : 1);
  }

  double current(const Cell& cell, double dt_s) const {
    return finished_ ? 0.0 : set_current(p_.steps[index()], cell, dt_s);
  }
  void after_tick(double dt_s, double voltage_v, double current_a, double soc);

  bool finished() const { return finished_; }
  int step() const { return n_; }
  int cycle() const { return cycle_; }
  double test_time_s() const { return t_; }
  double step_time_s() const { return r_.step_time_s; }
  const Execution& result() const { return out_; }

 private:
  std::size_t index() const { return static_cast<std::size_t>(n_ - 1); }
  double amps(const Amount& a) const { return a.c_rate ? a.value * o_.capacity_ah : a.value; }
  // The current that makes the voltage after the tick `target`, within
  // [lo, hi]; the voltage after a tick falls as the current rises.
  double solve(const Cell& cell, double dt_s, double target, double lo, double hi) const;
  double set_current(const Step& s, const Cell& cell, double dt_s) const;
  bool holds(const EndEntry& e, double now, double before) const;
  std::optional<std::size_t> fired_end(const Step& s, const Reading& r, const Reading& before) const;
  bool report_due(const Step& s, const Reading& r, const RecordRow& last) const;
  void record(const Reading& r);
  // Goes to step `n`, through the steps that take no time, to the next that
  // does; or ends the run (an End step, a step the procedure lacks).
  void enter(int n);
  int pass(const Step& s);  // Do, Loop, AdvCycle: the step to go to
  void end_step(std::string ended_by, int next);
  void stop(std::string why);

  const ProcedureFile& p_;
  const ExecutionOptions& o_;
  Execution out_;
  double t_ = 0;
  int n_ = 0;
  int cycle_ = 0;
  bool finished_ = false;
  double max_current_a_ = 0;
  double last_voltage_v_ = 0, last_soc_ = 0;
  std::size_t transitions_ = 0;
  Reading r_;          // the step in progress
  ExecutedStep done_;  // its record so far
  std::map<int, int> passes_;  // loop level -> passes completed
  std::vector<bool> ran_;
  std::vector<std::vector<bool>> fired_;
};

double ProcedureRun::Impl::solve(const Cell& cell, double dt_s, double target, double lo, double hi) const {
  if (cell.voltage_after(lo, dt_s) <= target) return lo;
  if (cell.voltage_after(hi, dt_s) >= target) return hi;
  for (int k = 0; k < kBisections; ++k) {
    const double mid = 0.5 * (lo + hi);
    (cell.voltage_after(mid, dt_s) > target ? lo : hi) = mid;
  }
  return 0.5 * (lo + hi);
}

double ProcedureRun::Impl::set_current(const Step& s, const Cell& cell, double dt_s) const {
  const double dir = direction(s);
  if (dir == 0) return 0;
  const double v = cell.voltage();
  double i = 0;
  switch (s.mode) {
    case StepMode::kCurrent: i = dir * amps(*s.value); break;
    case StepMode::kPower: i = dir * s.value->value / std::max(v, 1e-3); break;
    case StepMode::kResistance: i = v / s.value->value; break;
    case StepMode::kVoltage: {
      const double limit = s.current_limit ? amps(*s.current_limit) : max_current_a_;
      return dir > 0 ? solve(cell, dt_s, s.value->value, 0, limit) : solve(cell, dt_s, s.value->value, -limit, 0);
    }
    case StepMode::kNone: return 0;
  }
  if (s.current_limit) i = std::clamp(i, -amps(*s.current_limit), amps(*s.current_limit));
  if (s.voltage_limit) {
    // CC-CV: the set current until the voltage would pass the limit, then the
    // current that holds it there.
    const double limit = s.voltage_limit->value;
    const double after = cell.voltage_after(i, dt_s);
    if (dir > 0 && after < limit) i = solve(cell, dt_s, limit, 0, i);
    if (dir < 0 && after > limit) i = solve(cell, dt_s, limit, i, 0);
  }
  return i;
}

bool ProcedureRun::Impl::holds(const EndEntry& e, double now, double before) const {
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

std::optional<std::size_t> ProcedureRun::Impl::fired_end(const Step& s, const Reading& r, const Reading& before) const {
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
    const bool ignored = std::find(o_.ignored_ends.begin(), o_.ignored_ends.end(), std::pair{s.number, k}) !=
                         o_.ignored_ends.end();
    if (!ignored && e.type != EndType::kLoopCount && holds(e, value(r), value(before))) return k;
  }
  return std::nullopt;
}

bool ProcedureRun::Impl::report_due(const Step& s, const Reading& r, const RecordRow& last) const {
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

void ProcedureRun::Impl::record(const Reading& r) {
  out_.records.push_back({r.test_time_s, r.step_time_s, n_, cycle_, r.current_a, r.voltage_v, r.charge_ah,
                          r.energy_wh});
}

void ProcedureRun::Impl::enter(int n) {
  while (true) {
    if (n < 0) return stop(fmt::format("stopped at step {}: its Loop has no Do before it", -n));
    if (n == 0 || n > static_cast<int>(p_.steps.size())) {
      return stop(fmt::format("stopped: the procedure went to step {}, which it does not have", n));
    }
    if (++transitions_ > o_.max_transitions) {
      return stop(fmt::format("stopped after {} steps entered, at step {} (a loop of steps that take no time?)",
                              o_.max_transitions, n));
    }
    n_ = n;
    const Step& s = p_.steps[index()];
    ran_[index()] = true;
    if (s.type == StepType::kEnd) {
      out_.reached_end = true;
      return stop("");
    }
    if (takes_time(s)) {
      r_ = Reading{};
      r_.test_time_s = t_;
      r_.voltage_v = last_voltage_v_;
      done_ = ExecutedStep{};
      done_.step = n;
      done_.cycle = cycle_;
      done_.start_s = t_;
      record(r_);
      return;
    }
    n = pass(s);
  }
}

int ProcedureRun::Impl::pass(const Step& s) {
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
      return -s.number;  // no Do: enter() stops, naming the step
    }
    default: return s.number + 1;
  }
}

void ProcedureRun::Impl::end_step(std::string ended_by, int next) {
  if (out_.records.back().test_time_s != r_.test_time_s || out_.records.back().step != n_) record(r_);
  done_.ended_by = std::move(ended_by);
  done_.end_s = t_;
  done_.next_step = next;
  done_.charge_ah = r_.charge_ah;
  done_.energy_wh = r_.energy_wh;
  done_.end_voltage_v = r_.voltage_v;
  done_.end_soc = last_soc_;
  out_.steps.push_back(done_);
}

void ProcedureRun::Impl::stop(std::string why) {
  if (finished_) return;
  finished_ = true;
  if (!out_.reached_end) out_.stopped = std::move(why);
  out_.duration_s = t_;
  out_.final_soc = last_soc_;
  for (std::size_t i = 0; i < p_.steps.size(); ++i) {
    if (!ran_[i]) {
      out_.never_ran.push_back(static_cast<int>(i) + 1);
      continue;
    }
    for (std::size_t k = 0; k < fired_[i].size(); ++k) {
      if (!fired_[i][k]) out_.ends_never_fired.push_back({static_cast<int>(i) + 1, k});
    }
  }
}

void ProcedureRun::Impl::after_tick(double dt_s, double voltage_v, double current_a, double soc) {
  if (finished_) return;
  const Step& s = p_.steps[index()];
  const Reading before = r_;
  t_ += dt_s;
  r_.step_time_s += dt_s;
  r_.test_time_s = t_;
  r_.current_a = current_a;
  r_.voltage_v = voltage_v;
  r_.charge_ah += current_a * dt_s / 3600.0;
  r_.energy_wh += current_a * voltage_v * dt_s / 3600.0;
  r_.dv_dt = (voltage_v - before.voltage_v) / dt_s;
  last_voltage_v_ = voltage_v;
  last_soc_ = soc;
  if (!std::isfinite(voltage_v) || soc < -0.05 || soc > 1.05) {
    end_step("the cell left the model's range", 0);
    return stop(fmt::format("stopped in step {} at {} s: the cell left the model's range (SOC {:.3f}, {:.4g} V); "
                            "no end entry of the step fired before it",
                            s.number, t_, soc, voltage_v));
  }
  if (const auto k = fired_end(s, r_, before)) {
    fired_[index()][*k] = true;
    const int next = s.ends[*k].goto_step;
    end_step(describe_end(s.ends[*k]), next);
    return enter(next);
  }
  if (report_due(s, r_, out_.records.back())) record(r_);
  if (t_ >= o_.max_test_time_s - 1e-9) {
    end_step("the test time limit", 0);
    stop(fmt::format("stopped at the test time limit ({} s) in step {}", o_.max_test_time_s, s.number));
  }
}

ProcedureRun::ProcedureRun(const ProcedureFile& p, const ExecutionOptions& options, double voltage_v) {
  const std::vector<std::string> refused = unsupported(p, options);
  if (!refused.empty()) throw std::invalid_argument(refused.front());
  if (!(options.dt_s > 0)) throw std::invalid_argument("the time step must be positive");
  impl_ = std::make_unique<Impl>(p, options, voltage_v);
}
ProcedureRun::~ProcedureRun() = default;
ProcedureRun::ProcedureRun(ProcedureRun&&) noexcept = default;
ProcedureRun& ProcedureRun::operator=(ProcedureRun&&) noexcept = default;
double ProcedureRun::current(const Cell& cell, double dt_s) const { return impl_->current(cell, dt_s); }
void ProcedureRun::after_tick(double dt_s, double voltage_v, double current_a, double soc) {
  impl_->after_tick(dt_s, voltage_v, current_a, soc);
}
bool ProcedureRun::finished() const { return impl_->finished(); }
int ProcedureRun::step() const { return impl_->step(); }
int ProcedureRun::cycle() const { return impl_->cycle(); }
double ProcedureRun::test_time_s() const { return impl_->test_time_s(); }
double ProcedureRun::step_time_s() const { return impl_->step_time_s(); }
const Execution& ProcedureRun::result() const { return impl_->result(); }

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
  ProcedureRun run(p, options, cell.voltage());
  while (!run.finished()) {
    const double i = run.current(cell, options.dt_s);
    cell.advance(i, options.dt_s);
    run.after_tick(options.dt_s, cell.voltage(), i, cell.soc());
  }
  return run.result();
}

}  // namespace hilstand::maccor
