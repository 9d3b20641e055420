#include "maccor/procedure_check.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <map>

namespace hilstand::maccor {
namespace {

std::string number(double v) { return fmt::format("{}", v); }

// "2C" or "1.5 A": a current or capacity as written, with its unit.
std::string quantity(const Amount& a, std::string_view unit) {
  return a.c_rate ? fmt::format("{}C", number(a.value)) : fmt::format("{} {}", number(a.value), unit);
}

// "5 s", "15 min", "1 h 30 min", "2 h 0 min 5.5 s".
std::string duration(double s) {
  if (s < 60 || s >= 1e9) return fmt::format("{} s", number(s));  // past 30 years, seconds say it best
  const long whole = static_cast<long>(std::floor(s));
  const double rest = s - static_cast<double>(whole - whole % 60);
  const long h = whole / 3600, m = whole / 60 % 60;
  std::string out = h ? fmt::format("{} h", h) : "";
  if (m || (h && rest > 0)) out += fmt::format("{}{} min", out.empty() ? "" : " ", m);
  if (rest > 0) out += fmt::format(" {} s", number(rest));
  return out;
}

std::string_view unit_of(EndType t) {
  switch (t) {
    case EndType::kVoltage: return "V";
    case EndType::kCurrent: return "A";
    case EndType::kPower: return "W";
    case EndType::kResistance: return "ohm";
    case EndType::kCapacity: return "Ah";
    case EndType::kEnergy: return "Wh";
    case EndType::kDvDt: return "V/s";
    default: return "";
  }
}

std::string_view unit_of(ReportType t) {
  switch (t) {
    case ReportType::kVoltage: return "V";
    case ReportType::kCurrent: return "A";
    case ReportType::kPower: return "W";
    case ReportType::kCapacity: return "Ah";
    case ReportType::kEnergy: return "Wh";
    default: return "s";
  }
}

bool is_power_step(const Step& s) {
  return s.type == StepType::kCharge || s.type == StepType::kDischarge || s.type == StepType::kChargeFunction ||
         s.type == StepType::kDischargeFunction || s.type == StepType::kFastWave;
}

// Whether `e` could ever fire on step `s`, on an ideal cycler: not a current
// end on a step that holds its current (CC with no voltage limit, the end's
// comparison not already true), nor a voltage end on a step that holds its
// voltage. Every other end can (time passes, charge and voltage move).
bool can_fire(const Step& s, const EndEntry& e) {
  const auto holds = [&](double held) {
    switch (e.op) {
      case Operator::kEqual: return held == e.value.value;
      case Operator::kLessOrEqual: return held <= e.value.value;
      case Operator::kGreaterOrEqual: return held >= e.value.value;
      case Operator::kLess: return held < e.value.value;
      case Operator::kGreater: return held > e.value.value;
    }
    return true;
  };
  const bool set_step = s.type == StepType::kCharge || s.type == StepType::kDischarge;
  if (e.type == EndType::kCurrent && set_step && s.mode == StepMode::kCurrent && !s.voltage_limit && s.value &&
      s.value->c_rate == e.value.c_rate) {
    return holds(s.value->value);
  }
  if (e.type == EndType::kVoltage && set_step && s.mode == StepMode::kVoltage && s.value) return holds(s.value->value);
  if (e.type == EndType::kLoopCount) return s.type == StepType::kLoop;
  return true;
}

void check_loops(const ProcedureFile& p, std::vector<ProcedureProblem>& out) {
  std::map<int, const Step*> open;  // level -> its Do
  for (const Step& s : p.steps) {
    if (s.type == StepType::kDo) {
      if (open.count(s.level)) {
        out.push_back({ProblemKind::kDoWithoutLoop, open[s.level]->number, open[s.level]->line,
                       fmt::format("step {}: Do {} is opened again at step {} before a Loop {} closes it",
                                   open[s.level]->number, s.level, s.number, s.level)});
      }
      open[s.level] = &s;
    } else if (s.type == StepType::kLoop) {
      if (!open.count(s.level)) {
        out.push_back({ProblemKind::kLoopWithoutDo, s.number, s.line,
                       fmt::format("step {}: Loop {} has no Do {} before it: the tester refuses a loop with no "
                                   "start (add a Do {} step where the loop begins)",
                                   s.number, s.level, s.level, s.level)});
      }
      open.erase(s.level);
      const bool counted =
          std::any_of(s.ends.begin(), s.ends.end(), [](const EndEntry& e) { return e.type == EndType::kLoopCount; });
      if (!counted) {
        out.push_back({ProblemKind::kLoopWithoutCount, s.number, s.line,
                       fmt::format("step {}: Loop {} has no Loop Cnt end entry, so it never exits (add one: "
                                   "Loop Cnt = N, going to the step after the loop)",
                                   s.number, s.level)});
      }
    }
  }
  for (const auto& [level, s] : open) {
    out.push_back({ProblemKind::kDoWithoutLoop, s->number, s->line,
                   fmt::format("step {}: Do {} is never closed by a Loop {}", s->number, level, level)});
  }
}

void check_step(const Step& s, const ProcedureFile& p, const ChannelLimits& limits,
                std::vector<ProcedureProblem>& out) {
  const int steps = static_cast<int>(p.steps.size());
  for (const EndEntry& e : s.ends) {
    if (e.goto_step > steps) {
      out.push_back({ProblemKind::kGotoMissingStep, s.number, e.line,
                     fmt::format("step {}: the end entry '{}' goes to step {}, and the procedure has {} steps",
                                 s.number, describe_end(e), e.goto_step, steps)});
    }
  }
  const bool ends_itself = s.type == StepType::kFastWave;  // the waveform's own end ends it
  if (is_power_step(s) || s.type == StepType::kRest) {
    const bool any = std::any_of(s.ends.begin(), s.ends.end(), [&](const EndEntry& e) { return can_fire(s, e); });
    if (!any && !ends_itself) {
      out.push_back({ProblemKind::kCannotEnd, s.number, s.line,
                     s.ends.empty()
                         ? fmt::format("step {} ({}) has no end entry, so it never ends (add a StepTime end)",
                                       s.number, describe_action(s))
                         : fmt::format("step {} ({}) cannot end: none of its end entries can fire while the step "
                                       "holds its {} (add a StepTime end)",
                                       s.number, describe_action(s), s.mode == StepMode::kCurrent ? "current" : "voltage")});
    }
  }
  const bool charge = s.type == StepType::kCharge || s.type == StepType::kChargeFunction;
  if (charge && s.mode != StepMode::kVoltage) {
    const bool voltage_or_time = std::any_of(s.ends.begin(), s.ends.end(), [](const EndEntry& e) {
      return e.type == EndType::kVoltage || e.type == EndType::kStepTime || e.type == EndType::kTestTime;
    });
    if (!voltage_or_time) {
      out.push_back({ProblemKind::kChargeWithoutVoltageOrTimeEnd, s.number, s.line,
                     fmt::format("step {} ({}) has no voltage or time end: nothing stops it overcharging the cell "
                                 "if its other ends never fire (add Voltage >= the cell's maximum)",
                                 s.number, describe_action(s))});
    }
  }
  if (limits.max_current_a) {
    auto over = [&](const Amount& a, std::string_view what) {
      const std::optional<double> amps = amperes(a, limits);
      if (amps && std::abs(*amps) > *limits.max_current_a) {
        out.push_back({ProblemKind::kCurrentBeyondRange, s.number, s.line,
                       fmt::format("step {}: its {} of {} is beyond the channel's {} A", s.number, what,
                                   a.c_rate ? fmt::format("{} ({} A)", quantity(a, "A"), number(*amps))
                                            : quantity(a, "A"),
                                   number(*limits.max_current_a))});
      }
    };
    if (s.mode == StepMode::kCurrent && s.value) over(*s.value, "current");
    if (s.current_limit) over(*s.current_limit, "current limit");
  }
}

}  // namespace

std::optional<double> amperes(const Amount& a, const ChannelLimits& limits) {
  if (!a.c_rate) return a.value;
  if (!limits.capacity_ah) return std::nullopt;
  return a.value * *limits.capacity_ah;
}

std::string describe_action(const Step& s) {
  const std::string_view verb = s.type == StepType::kCharge || s.type == StepType::kChargeFunction ? "charge" : "discharge";
  switch (s.type) {
    case StepType::kRest: return "rest";
    case StepType::kCharge:
    case StepType::kDischarge: {
      if (!s.value) return std::string(verb);
      std::string out;
      switch (s.mode) {
        case StepMode::kCurrent: out = fmt::format("{} at {}", verb, quantity(*s.value, "A")); break;
        case StepMode::kVoltage: out = fmt::format("{} holding {} V", verb, number(s.value->value)); break;
        case StepMode::kPower: out = fmt::format("{} at {} W", verb, number(s.value->value)); break;
        case StepMode::kResistance: out = fmt::format("{} through {} ohm", verb, number(s.value->value)); break;
        case StepMode::kNone: out = std::string(verb); break;
      }
      if (s.voltage_limit && s.mode != StepMode::kVoltage) {
        out += fmt::format(", then {} V (CC-CV)", number(s.voltage_limit->value));
      }
      if (s.current_limit) out += fmt::format(", at most {}", quantity(*s.current_limit, "A"));
      if (s.power_limit) out += fmt::format(", at most {} W", number(s.power_limit->value));
      return out;
    }
    case StepType::kChargeFunction:
    case StepType::kDischargeFunction:
      return fmt::format("{}, {} = {}", verb, s.mode == StepMode::kNone ? "value" : fmt::format("{}", to_string(s.mode)),
                         s.formula);
    case StepType::kFastWave: return fmt::format("play waveform {}", s.waveform);
    case StepType::kDo: return fmt::format("loop {} starts", s.level);
    case StepType::kLoop: {
      for (const EndEntry& e : s.ends) {
        if (e.type == EndType::kLoopCount) {
          return fmt::format("loop {}: again from its Do, {} passes in all", s.level, number(e.value.value));
        }
      }
      return fmt::format("loop {}: again from its Do", s.level);
    }
    case StepType::kAdvanceCycle: return "next cycle (the cycle count goes up by one)";
    case StepType::kEnd: return "end of test";
  }
  return "";
}

std::string describe_end(const EndEntry& e) {
  std::string what;
  switch (e.type) {
    case EndType::kStepTime: what = fmt::format("step time {} {}", to_string(e.op), duration(e.value.value)); break;
    case EndType::kTestTime: what = fmt::format("test time {} {}", to_string(e.op), duration(e.value.value)); break;
    case EndType::kLoopCount: what = fmt::format("loop count {} {}", to_string(e.op), number(e.value.value)); break;
    case EndType::kVoltage: what = fmt::format("voltage {} {}", to_string(e.op), quantity(e.value, "V")); break;
    case EndType::kCurrent: what = fmt::format("current {} {}", to_string(e.op), quantity(e.value, "A")); break;
    default:
      what = fmt::format("{} {} {}", to_string(e.type), to_string(e.op),
                         e.value.c_rate ? quantity(e.value, "") : fmt::format("{} {}", number(e.value.value),
                                                                              unit_of(e.type)));
      break;
  }
  if (e.channel_safety) what += " (channel safety)";
  return what;
}

std::vector<ProcedureProblem> check_procedure(const ProcedureFile& p, const ChannelLimits& limits) {
  std::vector<ProcedureProblem> out;
  check_loops(p, out);
  for (const Step& s : p.steps) check_step(s, p, limits, out);
  if (std::none_of(p.steps.begin(), p.steps.end(), [](const Step& s) { return s.type == StepType::kEnd; })) {
    out.push_back({ProblemKind::kNoEndStep, 0, 0,
                   "the procedure has no End step: the tester ends a test at one (add End as the last step)"});
  }
  std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a.step < b.step; });
  return out;
}

std::string steps_table(const ProcedureFile& p, const std::vector<ProcedureProblem>& problems) {
  std::string out = fmt::format("{}: {} steps", p.path, p.steps.size());
  if (!p.editor_version.empty()) out += fmt::format(" (Maccor procedure, editor {}", p.editor_version);
  if (p.format_version) out += fmt::format(", format {}", p.format_version);
  if (!p.editor_version.empty()) out += ")";
  if (!p.description.empty()) out += fmt::format(": {}", p.description);
  out += "\n\n";
  std::size_t does_width = 4;
  for (const Step& s : p.steps) does_width = std::max(does_width, describe_action(s).size());
  does_width = std::min<std::size_t>(does_width, 48);
  out += fmt::format("{:>4}  {:<9} {:<{}}  {:<40} {}\n", "step", "type", "does", does_width, "ends when", "then");
  for (const Step& s : p.steps) {
    const std::string type =
        s.level ? fmt::format("{} {}", to_string(s.type), s.level) : std::string(to_string(s.type));
    const std::string does = describe_action(s);
    if (s.ends.empty()) {
      out += fmt::format("{:>4}  {:<9} {:<{}}  {:<40} {}\n", s.number, type, does, does_width,
                         s.type == StepType::kEnd ? "" : "-", s.type == StepType::kEnd ? "" : "next step");
    }
    for (std::size_t k = 0; k < s.ends.size(); ++k) {
      const EndEntry& e = s.ends[k];
      std::string then = fmt::format("step {}", e.goto_step);
      if (e.goto_step >= 1 && e.goto_step <= static_cast<int>(p.steps.size()) &&
          p.steps[static_cast<std::size_t>(e.goto_step - 1)].type == StepType::kEnd) {
        then += " (end)";
      }
      out += k == 0 ? fmt::format("{:>4}  {:<9} {:<{}}  ", s.number, type, does, does_width)
                    : fmt::format("{:>4}  {:<9} {:<{}}  ", "", "", "", does_width);
      out += fmt::format("{:<40} {}\n", describe_end(e), then);
    }
    for (const ReportEntry& r : s.reports) {
      const bool time = r.type == ReportType::kStepTime || r.type == ReportType::kTestTime;
      out += fmt::format("{:>4}  {:<9} {:<{}}  record every {} of {}\n", "", "", "", does_width,
                         time ? duration(r.value.value) : quantity(r.value, unit_of(r.type)),
                         to_string(r.type));
    }
  }
  out += problems.empty() ? "\nno problems found\n" : fmt::format("\n{} problem(s):\n", problems.size());
  for (const ProcedureProblem& pr : problems) out += fmt::format("  {}\n", pr.message);
  return out;
}

}  // namespace hilstand::maccor
