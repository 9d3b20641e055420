// The [procedure] table of an experiment file: steps with stop conditions,
// loops unrolled. Reference: README.md beside this file ("Procedures").

#include <fmt/format.h>

#include <cmath>
#include <limits>

#include "common/error.h"
#include "common/enum_text.h"
#include "experiments/reader.h"
#include "model/load_profile.h"

namespace hilstand::experiments::detail {
namespace {

// Unrolled, a procedure may not grow past this many steps (a typo in a
// nested repeat count should not take the machine's memory).
constexpr std::size_t kMaxSteps = 100000;
constexpr int kMaxRepeat = 10000;

struct Context {
  Reader& rd;
  Experiment& e;
  Procedure& p;
  bool ok = true;
  bool too_many = false;
};

void fail(Context& c, const toml::node* where, std::string message) {
  c.rd.toml().error(where, std::move(message));
  c.ok = false;
}

// The until_* keys and duration of a step or a loop.
std::vector<StopCondition> read_conditions(Context& c, const toml::table& t, const std::string& what) {
  TomlReader& r = c.rd.toml();
  const SafetyLimits& s = c.e.safety;
  std::vector<StopCondition> out;
  const auto positive_time = [](double v) { return v > 0; };
  if (const auto d = c.rd.quantity(t, "duration", Dimension::kTime, false, positive_time, "a time > 0 s", "s")) {
    out.push_back({StopCondition::Kind::kDuration, *d});
  } else if (t.contains("duration")) {
    c.ok = false;
  }
  struct VoltageKey {
    const char* key;
    StopCondition::Kind kind;
  };
  const VoltageKey voltages[] = {
      {"until_pack_voltage_below", StopCondition::Kind::kPackVoltageBelow},
      {"until_pack_voltage_above", StopCondition::Kind::kPackVoltageAbove},
      {"until_string_voltage_below", StopCondition::Kind::kStringVoltageBelow},
      {"until_string_voltage_above", StopCondition::Kind::kStringVoltageAbove},
  };
  const double packs = static_cast<double>(std::max<std::size_t>(c.e.battery.packs.size(), 1));
  for (const auto& [key, kind] : voltages) {
    const auto v = c.rd.quantity(t, key, Dimension::kVoltage, false, [](double x) { return x > 0; },
                                 "a positive voltage", "V");
    if (!v) {
      if (t.contains(key)) c.ok = false;
      continue;
    }
    const bool string = kind == StopCondition::Kind::kStringVoltageBelow || kind == StopCondition::Kind::kStringVoltageAbove;
    const double scale = string ? packs : 1.0;
    const bool below = kind == StopCondition::Kind::kPackVoltageBelow || kind == StopCondition::Kind::kStringVoltageBelow;
    // A condition the software limits pre-empt would never end the step: the
    // run would end (cut-off) or fail (over-voltage) first.
    if (below && *v <= s.pack_min_voltage_v * scale) {
      fail(c, r.node(t, key),
           fmt::format("{} '{}' = {:g} V is at or below the experiment's cut-off ({:g} V {}, [safety] pack_min_voltage): "
                       "the cut-off ends the run first. Raise it above the cut-off, or leave it out and let the "
                       "cut-off end the run",
                       what, key, *v, s.pack_min_voltage_v * scale, string ? "for the string" : "per pack"));
      continue;
    }
    if (!below && *v >= s.pack_max_voltage_v * scale) {
      fail(c, r.node(t, key),
           fmt::format("{} '{}' = {:g} V is at or above the experiment's limit ({:g} V {}, [safety] "
                       "pack_max_voltage): the limit ends the run first",
                       what, key, *v, s.pack_max_voltage_v * scale, string ? "for the string" : "per pack"));
      continue;
    }
    out.push_back({kind, *v});
  }
  if (const auto q = c.rd.quantity(t, "until_charge", Dimension::kCharge, false, [](double x) { return x > 0; },
                                   "a positive charge", "C")) {
    out.push_back({StopCondition::Kind::kCharge, *q});
  } else if (t.contains("until_charge")) {
    c.ok = false;
  }
  return out;
}

// A current the step sets, within the experiment's limits.
std::optional<double> read_current(Context& c, const toml::table& t, std::string_view key, bool required,
                                   const std::string& what) {
  const SafetyLimits& s = c.e.safety;
  const auto v = c.rd.toml().quantity(t, key, Dimension::kCurrent, required);
  if (!v) {
    if (required || t.contains(key)) c.ok = false;
    return v;
  }
  if (*v > s.max_discharge_current_a || *v < -s.max_charge_current_a) {
    fail(c, c.rd.toml().node(t, key),
         fmt::format("{} '{}' = {:g} A is outside the experiment's limits ({:g} A discharge, {:g} A charge; [safety] "
                     "max_discharge_current and max_charge_current)",
                     what, key, *v, s.max_discharge_current_a, s.max_charge_current_a));
    return std::nullopt;
  }
  return v;
}

void read_steps(Context& c, const toml::array& list, std::vector<std::size_t> loops, const std::string& where);

// One step as its kind's reader sees it.
struct Step {
  Context& c;
  const toml::table& t;
  const std::string& name;
  const std::string& what;  // "step 'NAME':", to begin a message
  const std::string& kind;
};

// Each key the step has that a step of its kind does not take: `own`, and
// duration and the until_* conditions.
void check_keys(const Step& s, std::initializer_list<std::string_view> own) {
  const std::initializer_list<std::string_view> conditions = {"duration", "until_pack_voltage_below",
                                                              "until_pack_voltage_above", "until_string_voltage_below",
                                                              "until_string_voltage_above", "until_charge"};
  const std::string& k = s.kind;
  std::vector<std::string_view> keys = {"kind", "name"};
  keys.insert(keys.end(), own.begin(), own.end());
  keys.insert(keys.end(), conditions.begin(), conditions.end());
  for (const auto& [key, node] : s.t) {
    if (std::find(keys.begin(), keys.end(), key.str()) == keys.end()) {
      std::string allowed;
      for (const auto& a : own) allowed += fmt::format("{}'{}'", allowed.empty() ? "" : ", ", a);
      fail(s.c, &node,
           fmt::format("{} unknown key '{}' for kind = \"{}\" (a {} step takes {}{}duration and until_* conditions)",
                       s.what, excerpt(key.str()), k, k, allowed, allowed.empty() ? "" : ", "));
    }
  }
}

// A loop's steps, unrolled: read once per pass.
void read_loop(const Step& s, const std::vector<std::size_t>& loops) {
  Context& c = s.c;
  const toml::table& t = s.t;
  const std::string& what = s.what;
  TomlReader& r = c.rd.toml();
  check_keys(s, {"repeat", "step"});
  std::optional<std::int64_t> repeat = r.integer(t, "repeat");
  if (!repeat) c.ok = false;
  if (repeat && (*repeat < 1 || *repeat > kMaxRepeat)) {
    fail(c, r.node(t, "repeat"), fmt::format("{} 'repeat' = {} is out of range: expected 1..{}", what, *repeat, kMaxRepeat));
    repeat.reset();
  }
  // A bad repeat count still has its steps checked, once.
  if (!repeat) repeat = 1;
  const toml::array* inner = t.get_as<toml::array>("step");
  if (!inner || inner->empty() || !inner->is_array_of_tables()) {
    fail(c, &t, fmt::format("{} a loop needs its steps: one [[...step]] table each under it", what));
    return;
  }
  ProcedureLoop loop;
  loop.name = s.name;
  loop.repeat = static_cast<int>(*repeat);
  loop.until = read_conditions(c, t, what);
  const std::size_t index = c.p.loops.size();
  loop.first_step = c.p.steps.size();
  c.p.loops.push_back(loop);
  std::vector<std::size_t> nested = loops;
  nested.push_back(index);
  for (int pass = 1; pass <= loop.repeat && !c.too_many; ++pass) {
    // The loop's steps are read again each pass: the same checks, one report
    // (problems are reported on the first pass only).
    const std::size_t before = r.diagnostics().size();
    read_steps(c, *inner, nested, loop.repeat > 1 ? fmt::format(" (pass {} of {})", pass, loop.repeat) : "");
    if (r.diagnostics().size() != before) break;
  }
  c.p.loops[index].end_step = c.p.steps.size();
}

// Each kind's reader fills its part of `step`; false where the step is not read.
bool read_current_step(const Step& s, ProcedureStep& step) {
  check_keys(s, {"current"});
  step.kind = ProcedureStep::Kind::kCurrent;
  const auto i = read_current(s.c, s.t, "current", true, s.what);
  if (!i) return false;
  step.current_a = *i;
  return true;
}

bool read_power_step(const Step& s, ProcedureStep& step) {
  Context& c = s.c;
  const toml::table& t = s.t;
  TomlReader& r = c.rd.toml();
  check_keys(s, {"power"});
  step.kind = ProcedureStep::Kind::kPower;
  const auto w = r.quantity(t, "power", Dimension::kPower, true);
  if (!w) {
    c.ok = false;
    return false;
  }
  // At the cut-off voltage the string draws the most current for this power.
  const double packs = static_cast<double>(std::max<std::size_t>(c.e.battery.packs.size(), 1));
  const double worst_a = std::abs(*w) / (packs * c.e.safety.pack_min_voltage_v);
  const double limit_a = *w >= 0 ? c.e.safety.max_discharge_current_a : c.e.safety.max_charge_current_a;
  if (worst_a > limit_a) {
    fail(c, r.node(t, "power"),
         fmt::format("{} 'power' = {:g} W draws up to {:.2f} A at the cut-off ({:g} V for the string), beyond the "
                     "experiment's {:g} A {} limit ([safety])",
                     s.what, *w, worst_a, packs * c.e.safety.pack_min_voltage_v, limit_a,
                     *w >= 0 ? "discharge" : "charge"));
    return false;
  }
  step.power_w = *w;
  return true;
}

bool read_pulses_step(const Step& s, ProcedureStep& step) {
  Context& c = s.c;
  const toml::table& t = s.t;
  const std::string& what = s.what;
  check_keys(s, {"high", "low", "high_duration", "low_duration", "count"});
  step.kind = ProcedureStep::Kind::kPulses;
  const auto high = read_current(c, t, "high", true, what);
  const auto low = read_current(c, t, "low", false, what);
  const auto positive = [](double v) { return v > 0; };
  const auto high_s = c.rd.quantity(t, "high_duration", Dimension::kTime, true, positive, "a time > 0 s", "s");
  const auto low_s = c.rd.quantity(t, "low_duration", Dimension::kTime, true, positive, "a time > 0 s", "s");
  const auto count = c.rd.number(t, "count", true, [](double v) { return v >= 1 && v <= 1e6 && v == std::floor(v); },
                                 "a whole number of pulses, 1 to 1000000");
  if (!high || (t.contains("low") && !low) || !high_s || !low_s || !count) {
    c.ok = false;
    return false;
  }
  step.high_a = *high;
  step.low_a = low.value_or(0.0);
  step.high_s = *high_s;
  step.low_s = *low_s;
  step.count = static_cast<int>(*count);
  return true;
}

bool read_profile_step(const Step& s, ProcedureStep& step) {
  Context& c = s.c;
  const toml::table& t = s.t;
  const std::string& what = s.what;
  TomlReader& r = c.rd.toml();
  check_keys(s, {"file"});
  step.kind = ProcedureStep::Kind::kProfile;
  const auto path = c.rd.file(t, "file", "current profile");
  if (!path) {
    c.ok = false;
    return false;
  }
  LoadProfile profile;
  try {
    profile = load_profile(*path);
    add_input(c.e.inputs, {InputRole::kProfile, *path, read_file_bytes(*path)});
  } catch (const InputError& err) {
    fail(c, r.node(t, "file"), fmt::format("{} current profile '{}' could not be loaded:\n{}", what, *path, err.what()));
    return false;
  }
  if (profile.kind != LoadProfile::Kind::kCurrent) {
    fail(c, r.node(t, "file"), fmt::format("{} '{}' is a power profile (power_w); a profile step replays current: give "
                                           "a profile with a current_a column", what, *path));
    return false;
  }
  const SafetyLimits& limits = c.e.safety;
  for (std::size_t i = 0; i < profile.value.size(); ++i) {
    const double a = profile.value[i];
    if (a > limits.max_discharge_current_a || a < -limits.max_charge_current_a) {
      fail(c, r.node(t, "file"),
           fmt::format("{} '{}' sample {} (t = {:g} s) is {:g} A, outside the experiment's limits ({:g} A discharge, "
                       "{:g} A charge)",
                       what, *path, i + 1, profile.time_s[i], a, limits.max_discharge_current_a,
                       limits.max_charge_current_a));
      return false;
    }
  }
  step.profile_path = *path;
  const double t0 = profile.start_s();
  for (double ts : profile.time_s) step.profile_time_s.push_back(ts - t0);
  step.profile_current_a = std::move(profile.value);
  return true;
}

void read_step(Context& c, const toml::table& t, const std::vector<std::size_t>& loops, const std::string& label) {
  TomlReader& r = c.rd.toml();
  const auto kind_text = r.string(t, "kind");
  if (!kind_text) {
    c.ok = false;
    return;
  }
  const std::string name = r.string(t, "name", false).value_or(label);
  const std::string what = fmt::format("step '{}':", name);
  const std::string& k = *kind_text;
  const Step s{c, t, name, what, k};

  if (k == "loop") {
    read_loop(s, loops);
    return;
  }

  ProcedureStep step;
  step.name = name;
  step.loops = loops;
  step.source_line = static_cast<std::size_t>(t.source().begin.line);
  bool read = true;
  const std::optional<ProcedureStep::Kind> kind = parse_step_kind(k);
  if (!kind) {
    fail(c, r.node(t, "kind"),
         fmt::format("{} kind = \"{}\" is not a step: expected one of {} or loop", what, excerpt(k),
                     texts_of(all_step_kinds())));
    return;
  }
  switch (*kind) {
    case ProcedureStep::Kind::kRest:
      check_keys(s, {});
      step.kind = ProcedureStep::Kind::kRest;
      break;
    case ProcedureStep::Kind::kCurrent: read = read_current_step(s, step); break;
    case ProcedureStep::Kind::kPower: read = read_power_step(s, step); break;
    case ProcedureStep::Kind::kPulses: read = read_pulses_step(s, step); break;
    case ProcedureStep::Kind::kProfile: read = read_profile_step(s, step); break;
  }
  if (!read) return;
  step.until = read_conditions(c, t, what);
  if (!std::isfinite(step_bound_s(step))) {
    fail(c, &t,
         fmt::format("{} give it a 'duration' (the longest it may last, e.g. duration = {{ value = 10, unit = \"h\" }}), "
                     "so the procedure always ends; its until_* conditions end it sooner",
                     what));
    return;
  }
  if (c.p.steps.size() >= kMaxSteps) {
    if (!c.too_many) fail(c, &t, fmt::format("the procedure unrolls to more than {} steps: lower a loop's 'repeat'", kMaxSteps));
    c.too_many = true;
    return;
  }
  step.name += label.empty() || label.front() != ' ' ? "" : label;
  c.p.steps.push_back(std::move(step));
}

void read_steps(Context& c, const toml::array& list, std::vector<std::size_t> loops, const std::string& pass) {
  std::size_t n = 0;
  for (const auto& node : list) {
    ++n;
    // An unnamed step is named by its place; a loop pass adds " (pass i of n)".
    const toml::table& t = *node.as_table();
    const std::string label = t.contains("name") ? pass : fmt::format("step {}{}", n, pass);
    read_step(c, t, loops, label);
    if (c.too_many) return;
  }
}

}  // namespace

void read_procedure(Reader& rd, const toml::table& root, Experiment& e, bool& ok) {
  ok = false;
  TomlReader& r = rd.toml();
  const toml::table* t = r.table(root, "procedure");
  if (!t) return;
  r.check_keys(*t, {"step"}, "[procedure]");
  const toml::array* steps = t->get_as<toml::array>("step");
  if (!steps || steps->empty() || !steps->is_array_of_tables()) {
    r.error(t->source(), "[procedure] needs its steps: one [[procedure.step]] table each, with 'kind' (\"rest\", "
                         "\"current\", \"power\", \"pulses\", \"profile\" or \"loop\")");
    return;
  }
  Procedure p;
  Context c{rd, e, p};
  read_steps(c, *steps, {}, "");
  if (!c.ok) return;
  e.procedure = std::move(p);
  ok = true;
}

}  // namespace hilstand::experiments::detail
