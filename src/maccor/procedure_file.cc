#include "maccor/procedure_file.h"

#include <expat.h>
#include <fmt/format.h>

#include <cctype>
#include <cmath>
#include <functional>
#include <fstream>
#include <memory>
#include <sstream>

#include "common/enum_text.h"
#include "common/fields.h"

namespace hilstand::maccor {
namespace {

constexpr EnumText<StepType> kStepTypes[] = {
    {StepType::kRest, "Rest"},
    {StepType::kCharge, "Charge"},
    {StepType::kDischarge, "Dischrge"},
    {StepType::kChargeFunction, "Chg Func"},
    {StepType::kDischargeFunction, "Dis Func"},
    {StepType::kFastWave, "FastWave"},
    {StepType::kDo, "Do"},
    {StepType::kLoop, "Loop"},
    {StepType::kAdvanceCycle, "AdvCycle"},
    {StepType::kEnd, "End"},
};
constexpr std::string_view kStepTypeList =
    "Rest, Charge, Dischrge, Chg Func, Dis Func, FastWave, Do 1..3, Loop 1..3, AdvCycle, End";

constexpr EnumText<StepMode> kModes[] = {
    {StepMode::kNone, ""},          {StepMode::kCurrent, "Current"},       {StepMode::kVoltage, "Voltage"},
    {StepMode::kPower, "Power"},    {StepMode::kResistance, "Resistance"},
};

constexpr EnumText<EndType> kEndTypes[] = {
    {EndType::kStepTime, "StepTime"}, {EndType::kTestTime, "TestTime"},     {EndType::kVoltage, "Voltage"},
    {EndType::kCurrent, "Current"},   {EndType::kPower, "Power"},           {EndType::kResistance, "Resistance"},
    {EndType::kCapacity, "Ah"},       {EndType::kEnergy, "Wh"},             {EndType::kDvDt, "dV/dt"},
    {EndType::kLoopCount, "Loop Cnt"},
};
// Other spellings of the same end types.
constexpr EnumText<EndType> kEndTypeAliases[] = {{EndType::kCapacity, "Capacity"}, {EndType::kEnergy, "Energy"}};
constexpr std::string_view kEndTypeList =
    "StepTime, TestTime, Voltage, Current, Power, Resistance, Ah (Capacity), Wh (Energy), dV/dt, Loop Cnt";

constexpr EnumText<Operator> kOperators[] = {
    {Operator::kEqual, "="}, {Operator::kLessOrEqual, "<="}, {Operator::kGreaterOrEqual, ">="},
    {Operator::kLess, "<"},  {Operator::kGreater, ">"},
};

constexpr EnumText<ReportType> kReportTypes[] = {
    {ReportType::kStepTime, "StepTime"}, {ReportType::kTestTime, "TestTime"}, {ReportType::kVoltage, "Voltage"},
    {ReportType::kCurrent, "Current"},   {ReportType::kPower, "Power"},       {ReportType::kCapacity, "Ah"},
    {ReportType::kEnergy, "Wh"},
};

// More passes than any loop a tester runs; a count beyond is a typo.
constexpr double kMostLoopPasses = 1e9;
// Larger than any procedure file: refused before it is parsed.
constexpr std::size_t kMostProcedureBytes = 64u << 20;

// ---- A small element tree, built with expat ----

struct Node {
  std::string name;
  std::string text;  // the character data directly inside, entities decoded
  int line = 0;
  std::vector<std::unique_ptr<Node>> children;

  const Node* child(std::string_view n) const {
    for (const auto& c : children) {
      if (c->name == n) return c.get();
    }
    return nullptr;
  }
  std::string child_text(std::string_view n) const {
    const Node* c = child(n);
    return c ? std::string(trim_blanks(c->text)) : std::string();
  }
};

struct TreeBuilder {
  XML_Parser parser = nullptr;
  std::unique_ptr<Node> root;
  std::vector<Node*> open;
};

void XMLCALL on_start(void* data, const XML_Char* name, const XML_Char**) {
  auto* b = static_cast<TreeBuilder*>(data);
  auto node = std::make_unique<Node>();
  node->name = name;
  node->line = static_cast<int>(XML_GetCurrentLineNumber(b->parser));
  Node* raw = node.get();
  if (b->open.empty()) {
    b->root = std::move(node);
  } else {
    b->open.back()->children.push_back(std::move(node));
  }
  b->open.push_back(raw);
}

void XMLCALL on_end(void* data, const XML_Char*) { static_cast<TreeBuilder*>(data)->open.pop_back(); }

void XMLCALL on_text(void* data, const XML_Char* s, int len) {
  auto* b = static_cast<TreeBuilder*>(data);
  if (!b->open.empty()) b->open.back()->text.append(s, static_cast<std::size_t>(len));
}

// The document's tree; nullptr with a problem for XML that does not parse.
std::unique_ptr<Node> parse_xml(const std::string& path, std::string_view text, std::vector<Diagnostic>& problems) {
  TreeBuilder b;
  std::unique_ptr<XML_ParserStruct, decltype(&XML_ParserFree)> parser(XML_ParserCreate(nullptr), &XML_ParserFree);
  if (!parser) throw std::bad_alloc();
  b.parser = parser.get();
  XML_SetUserData(b.parser, &b);
  XML_SetElementHandler(b.parser, on_start, on_end);
  XML_SetCharacterDataHandler(b.parser, on_text);
  if (XML_Parse(b.parser, text.data(), static_cast<int>(text.size()), XML_TRUE) != XML_STATUS_OK) {
    problems.push_back({path, static_cast<std::int64_t>(XML_GetCurrentLineNumber(b.parser)),
                        static_cast<std::int64_t>(XML_GetCurrentColumnNumber(b.parser)) + 1,
                        fmt::format("not well-formed XML: {} (a procedure file is XML as Maccor's procedure "
                                    "editor writes it)",
                                    XML_ErrorString(XML_GetErrorCode(b.parser)))});
    return nullptr;
  }
  return std::move(b.root);
}

// ---- From the tree to steps ----

class StepReader {
 public:
  StepReader(const std::string& path, std::vector<Diagnostic>& problems) : path_(path), problems_(problems) {}

  std::optional<Step> read(const Node& n, int number);

 private:
  void problem(int line, const std::string& field, const std::string& message) {
    problems_.push_back({path_, line, 0, fmt::format("step {}, {}: {}", number_, field, message)});
  }
  std::optional<Amount> amount(const Node& at, const std::string& field, std::string_view text, bool may_be_c_rate);
  void read_type(const Node& n, Step& s);
  void read_mode_and_value(const Node& n, Step& s);
  void read_limits(const Node& n, Step& s);
  void read_ends(const Node& n, Step& s);
  void read_reports(const Node& n, Step& s);
  std::optional<EndEntry> read_end(const Node& e);

  const std::string& path_;
  std::vector<Diagnostic>& problems_;
  int number_ = 0;
};

// Refuses children of `n` not named in `known`: nothing in a step is passed over unread.
template <std::size_t N>
bool only_known(const Node& n, const std::string_view (&known)[N], const std::function<void(const Node&)>& refuse) {
  bool ok = true;
  for (const auto& c : n.children) {
    bool found = false;
    for (const std::string_view k : known) found = found || c->name == k;
    if (!found) {
      refuse(*c);
      ok = false;
    }
  }
  return ok;
}

std::optional<Amount> StepReader::amount(const Node& at, const std::string& field, std::string_view text,
                                         bool may_be_c_rate) {
  std::string_view t = trim_blanks(text);
  Amount a;
  if (may_be_c_rate && !t.empty() && (t.back() == 'C' || t.back() == 'c')) {
    a.c_rate = true;
    t.remove_suffix(1);
  }
  const std::optional<double> v = parse_number(t);
  if (!v || !std::isfinite(*v)) {
    problem(at.line, field,
            fmt::format("'{}' is not a number{}", trim_blanks(text), may_be_c_rate ? " (or a C-rate such as 0.5C)" : ""));
    return std::nullopt;
  }
  a.value = *v;
  return a;
}

void StepReader::read_type(const Node& n, Step& s) {
  const std::string type = n.child_text("StepType");
  if (type.starts_with("Do ") || type.starts_with("Loop ")) {
    const bool is_do = type.starts_with("Do ");
    const std::string_view level = trim_blanks(std::string_view(type).substr(is_do ? 3 : 5));
    if (level.size() == 1 && level[0] >= '1' && level[0] <= '3') {
      s.type = is_do ? StepType::kDo : StepType::kLoop;
      s.level = level[0] - '0';
      return;
    }
  } else if (type != "Do" && type != "Loop") {
    if (const auto t = value_of(kStepTypes, type)) {
      s.type = *t;
      return;
    }
  }
  const Node* at = n.child("StepType");
  problem(at ? at->line : n.line, "StepType",
          type.empty() ? fmt::format("missing; a step is one of {}", kStepTypeList)
                       : fmt::format("'{}' is not a step type hilstand reads (it reads {}); nothing of the "
                                     "procedure is used",
                                     type, kStepTypeList));
}

void StepReader::read_mode_and_value(const Node& n, Step& s) {
  const Node* mode_node = n.child("StepMode");
  const int mode_line = mode_node ? mode_node->line : n.line;
  const std::string mode = n.child_text("StepMode");
  const std::optional<StepMode> m = value_of(kModes, mode);
  if (!m) {
    problem(mode_line, "StepMode",
            fmt::format("'{}' is not a mode hilstand reads (Current, Voltage, Power, Resistance)", mode));
    return;
  }
  s.mode = *m;
  const Node* value_node = n.child("StepValue");
  const int value_line = value_node ? value_node->line : n.line;
  const std::string value = n.child_text("StepValue");
  switch (s.type) {
    case StepType::kCharge:
    case StepType::kDischarge:
      if (s.mode == StepMode::kNone) {
        problem(mode_line, "StepMode", fmt::format("a {} step needs a mode (Current, Voltage, Power or Resistance)",
                                                   to_string(s.type)));
        return;
      }
      if (value.empty()) {
        problem(value_line, "StepValue", fmt::format("a {} step needs the {} it sets", to_string(s.type), mode));
        return;
      }
      s.value = amount(value_node ? *value_node : n, "StepValue", value, s.mode == StepMode::kCurrent);
      return;
    case StepType::kChargeFunction:
    case StepType::kDischargeFunction:
      if (s.mode == StepMode::kNone || value.empty()) {
        problem(value_line, "StepValue", "a function step needs a mode and its formula");
        return;
      }
      s.formula = value;
      return;
    case StepType::kFastWave:
      if (value.empty()) {
        problem(value_line, "StepValue", "a FastWave step needs the name of its waveform file");
        return;
      }
      s.waveform = value;
      return;
    default:
      if (s.mode != StepMode::kNone || !value.empty()) {
        problem(value_line, "StepMode/StepValue",
                fmt::format("a {} step sets nothing, but has mode '{}' and value '{}'", to_string(s.type), mode,
                            value));
      }
      return;
  }
}

void StepReader::read_limits(const Node& n, Step& s) {
  const Node* limits = n.child("Limits");
  if (!limits) return;
  static constexpr std::string_view kKnown[] = {"Voltage", "Current", "Power"};
  only_known(*limits, kKnown, [&](const Node& c) {
    problem(c.line, "Limits", fmt::format("<{}> is not a limit hilstand reads (Voltage, Current, Power)", c.name));
  });
  if (const Node* v = limits->child("Voltage")) s.voltage_limit = amount(*v, "Limits/Voltage", v->text, false);
  if (const Node* c = limits->child("Current")) s.current_limit = amount(*c, "Limits/Current", c->text, true);
  if (const Node* p = limits->child("Power")) s.power_limit = amount(*p, "Limits/Power", p->text, false);
}

std::optional<EndEntry> StepReader::read_end(const Node& e) {
  static constexpr std::string_view kKnown[] = {"EndType", "SpecialType", "Oper", "Step", "Value", "ChanSafetyEnd"};
  bool ok = only_known(e, kKnown, [&](const Node& c) {
    problem(c.line, "EndEntry", fmt::format("<{}> is not part of an end entry hilstand reads", c.name));
  });
  EndEntry end;
  end.line = e.line;
  const std::string type = e.child_text("EndType");
  auto t = value_of(kEndTypes, type);
  if (!t) t = value_of(kEndTypeAliases, type);
  if (!t) {
    problem(e.line, "EndEntry/EndType",
            fmt::format("'{}' is not an end type hilstand reads (it reads {})", type, kEndTypeList));
    return std::nullopt;
  }
  end.type = *t;
  end.special = e.child_text("SpecialType");
  if (!end.special.empty()) {
    problem(e.line, "EndEntry/SpecialType",
            fmt::format("'{}': hilstand reads end entries without a special type only", end.special));
    ok = false;
  }
  const std::string op = e.child_text("Oper");
  if (const auto o = value_of(kOperators, op)) {
    end.op = *o;
  } else {
    problem(e.line, "EndEntry/Oper", fmt::format("'{}' is not an operator (=, <=, >=, <, >)", op));
    ok = false;
  }
  const std::string step = e.child_text("Step");
  const std::optional<double> goto_step = parse_number(step);
  if (!goto_step || *goto_step != std::floor(*goto_step) || *goto_step < 1 || *goto_step > 9999) {
    problem(e.line, "EndEntry/Step", fmt::format("'{}' is not a step number (the step to go to, e.g. 023)", step));
    ok = false;
  } else {
    end.goto_step = static_cast<int>(*goto_step);
  }
  end.value_text = e.child_text("Value");
  if (end.type == EndType::kStepTime || end.type == EndType::kTestTime) {
    if (const auto s = parse_duration(end.value_text)) {
      end.value.value = *s;
    } else {
      problem(e.line, "EndEntry/Value", fmt::format("'{}' is not a time (hh:mm:ss, or seconds)", end.value_text));
      ok = false;
    }
  } else if (end.type == EndType::kLoopCount) {
    const std::optional<double> n = parse_number(end.value_text);
    if (!n || *n != std::floor(*n) || *n < 1 || *n > kMostLoopPasses) {
      problem(e.line, "EndEntry/Value", fmt::format("loop count '{}' is not a whole number from 1 to {}",
                                                    end.value_text, kMostLoopPasses));
      ok = false;
    } else {
      end.value.value = *n;
    }
  } else if (auto a = amount(e, "EndEntry/Value", end.value_text,
                             end.type == EndType::kCurrent || end.type == EndType::kCapacity)) {
    end.value = *a;
  } else {
    ok = false;
  }
  const std::string safety = e.child_text("ChanSafetyEnd");
  if (!safety.empty() && safety != "True" && safety != "False") {
    problem(e.line, "EndEntry/ChanSafetyEnd", fmt::format("'{}' is neither True nor False", safety));
    ok = false;
  }
  end.channel_safety = safety == "True";
  if (!ok) return std::nullopt;
  return end;
}

void StepReader::read_ends(const Node& n, Step& s) {
  const Node* ends = n.child("Ends");
  if (!ends) return;
  static constexpr std::string_view kKnown[] = {"EndEntry"};
  only_known(*ends, kKnown, [&](const Node& c) { problem(c.line, "Ends", fmt::format("<{}> is not an EndEntry", c.name)); });
  for (const auto& e : ends->children) {
    if (e->name != "EndEntry") continue;
    if (auto end = read_end(*e)) s.ends.push_back(*end);
  }
}

void StepReader::read_reports(const Node& n, Step& s) {
  const Node* reports = n.child("Reports");
  if (!reports) return;
  for (const auto& r : reports->children) {
    if (r->name != "ReportEntry") {
      problem(r->line, "Reports", fmt::format("<{}> is not a ReportEntry", r->name));
      continue;
    }
    static constexpr std::string_view kKnown[] = {"ReportType", "Value"};
    if (!only_known(*r, kKnown, [&](const Node& c) {
          problem(c.line, "ReportEntry", fmt::format("<{}> is not part of a report entry hilstand reads", c.name));
        })) {
      continue;
    }
    ReportEntry entry;
    entry.line = r->line;
    const std::string type = r->child_text("ReportType");
    const auto t = value_of(kReportTypes, type);
    if (!t) {
      problem(r->line, "ReportEntry/ReportType",
              fmt::format("'{}' is not a report type hilstand reads (StepTime, TestTime, Voltage, Current, Power, "
                          "Ah, Wh)",
                          type));
      continue;
    }
    entry.type = *t;
    entry.value_text = r->child_text("Value");
    if (entry.type == ReportType::kStepTime || entry.type == ReportType::kTestTime) {
      const auto sec = parse_duration(entry.value_text);
      if (!sec || *sec <= 0) {
        problem(r->line, "ReportEntry/Value", fmt::format("'{}' is not a positive time (hh:mm:ss)", entry.value_text));
        continue;
      }
      entry.value.value = *sec;
    } else if (auto a = amount(*r, "ReportEntry/Value", entry.value_text, entry.type == ReportType::kCurrent)) {
      entry.value = *a;
    } else {
      continue;
    }
    s.reports.push_back(entry);
  }
}

std::optional<Step> StepReader::read(const Node& n, int number) {
  number_ = number;
  const std::size_t before = problems_.size();
  static constexpr std::string_view kKnown[] = {"StepType", "StepMode", "StepValue", "Limits",  "Ends",   "Reports",
                                                "Range",    "Option1",  "Option2",   "Option3", "StepNote"};
  only_known(n, kKnown, [&](const Node& c) {
    problem(c.line, c.name, fmt::format("<{}> is not a field of a step hilstand reads", c.name));
  });
  Step s;
  s.number = number;
  s.line = n.line;
  read_type(n, s);
  if (problems_.size() > before) return std::nullopt;
  read_mode_and_value(n, s);
  read_limits(n, s);
  read_ends(n, s);
  read_reports(n, s);
  s.range = n.child_text("Range");
  s.options = n.child_text("Option1") + n.child_text("Option2") + n.child_text("Option3");
  s.note = n.child_text("StepNote");
  if (problems_.size() > before) return std::nullopt;
  return s;
}

void read_header(const Node& root, ProcedureFile& p) {
  const Node* header = root.child("header");
  if (!header) return;
  if (const Node* v = header->child("BuildTestVersion")) {
    p.editor_version = fmt::format("{}.{}.{}.{}", v->child_text("major"), v->child_text("minor"),
                                   v->child_text("release"), v->child_text("build"));
  }
  if (const Node* f = header->child("FileFormatVersion")) {
    p.format_version = static_cast<int>(parse_number(f->child_text("BTVersion")).value_or(0));
  }
  if (const Node* d = header->child("ProcDesc")) p.description = d->child_text("desc");
}

}  // namespace

std::string_view to_string(StepType t) { return text_of(kStepTypes, t); }
std::string_view to_string(StepMode m) { return text_of(kModes, m); }
std::string_view to_string(EndType t) { return text_of(kEndTypes, t); }
std::string_view to_string(Operator o) { return text_of(kOperators, o); }
std::string_view to_string(ReportType t) { return text_of(kReportTypes, t); }

bool looks_like_procedure(std::string_view text) {
  return text.substr(0, 4096).find("<MaccorTestProcedure") != std::string_view::npos;
}

std::optional<double> parse_duration(std::string_view text) {
  const std::string_view t = trim_blanks(text);
  if (t.empty()) return std::nullopt;
  double total = 0;
  std::size_t start = 0;
  int fields = 0;
  while (true) {
    const std::size_t colon = t.find(':', start);
    const std::string_view part = t.substr(start, colon == std::string_view::npos ? t.size() - start : colon - start);
    // A clock may leave a field empty for 0, as the editor writes "::.01" for 10 ms.
    const bool clock = t.find(':') != std::string_view::npos;
    const std::optional<double> v = part.empty() && clock ? std::optional<double>(0.0) : parse_number(part);
    if (!v || !std::isfinite(*v) || *v < 0 ||
        (!part.empty() && !std::isdigit(static_cast<unsigned char>(part[0])) && part[0] != '.')) {
      return std::nullopt;
    }
    const bool last = colon == std::string_view::npos;
    if (!last && *v != std::floor(*v)) return std::nullopt;  // only the seconds have a fraction
    total = total * 60 + *v;
    if (++fields > 3) return std::nullopt;
    if (last) break;
    start = colon + 1;
  }
  return total;
}

ReadProcedure parse_procedure(const std::string& path, std::string_view text) {
  ReadProcedure out;
  if (text.size() > kMostProcedureBytes) {
    out.problems.push_back({path, 0, 0,
                            fmt::format("{} bytes: larger than any procedure file (at most {} MiB)", text.size(),
                                        kMostProcedureBytes >> 20)});
    return out;
  }
  std::unique_ptr<Node> root = parse_xml(path, text, out.problems);
  if (!root) return out;
  if (root->name != "MaccorTestProcedure") {
    out.problems.push_back({path, root->line, 0,
                            fmt::format("the root element is <{}>, not <MaccorTestProcedure>: not a Maccor "
                                        "procedure file",
                                        root->name)});
    return out;
  }
  ProcedureFile p;
  p.path = path;
  read_header(*root, p);
  const Node* steps = root->child("ProcSteps");
  if (!steps) {
    out.problems.push_back({path, root->line, 0, "no <ProcSteps>: the procedure has no steps"});
    return out;
  }
  StepReader reader(path, out.problems);
  int number = 0;
  for (const auto& n : steps->children) {
    if (n->name != "TestStep") {
      out.problems.push_back({path, n->line, 0, fmt::format("<{}> in <ProcSteps> is not a <TestStep>", n->name)});
      continue;
    }
    if (auto s = reader.read(*n, ++number)) p.steps.push_back(std::move(*s));
  }
  if (number == 0) out.problems.push_back({path, steps->line, 0, "<ProcSteps> holds no <TestStep>"});
  if (out.problems.empty()) out.procedure = std::move(p);
  return out;
}

ReadProcedure read_procedure(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    ReadProcedure out;
    out.problems.push_back({path, 0, 0, "cannot open the file (check the path)"});
    return out;
  }
  std::ostringstream text;
  text << in.rdbuf();
  return parse_procedure(path, text.str());
}

}  // namespace hilstand::maccor
