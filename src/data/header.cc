#include "data/header.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cctype>

#include "common/error.h"
#include "common/fields.h"

namespace hilstand::data {
namespace {

std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

std::string letters_and_digits(std::string_view s) {
  std::string out;
  for (char c : s) {
    if (std::isalnum(static_cast<unsigned char>(c))) out += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  }
  return out;
}

struct UnitEntry {
  std::string_view name;
  Dimension dimension;
  double scale;
  bool clock = false;  // a clock layout: the field is hh:mm:ss, read to seconds
};

constexpr std::array kUnits{
    UnitEntry{"s", Dimension::kTime, 1},           UnitEntry{"sec", Dimension::kTime, 1},
    UnitEntry{"secs", Dimension::kTime, 1},        UnitEntry{"second", Dimension::kTime, 1},
    UnitEntry{"seconds", Dimension::kTime, 1},     UnitEntry{"ms", Dimension::kTime, 1e-3},
    UnitEntry{"millisecond", Dimension::kTime, 1e-3}, UnitEntry{"milliseconds", Dimension::kTime, 1e-3},
    UnitEntry{"min", Dimension::kTime, 60},        UnitEntry{"minute", Dimension::kTime, 60},
    UnitEntry{"minutes", Dimension::kTime, 60},    UnitEntry{"h", Dimension::kTime, 3600},
    UnitEntry{"hr", Dimension::kTime, 3600},       UnitEntry{"hour", Dimension::kTime, 3600},
    UnitEntry{"hours", Dimension::kTime, 3600},    UnitEntry{"a", Dimension::kCurrent, 1},
    UnitEntry{"amp", Dimension::kCurrent, 1},      UnitEntry{"amps", Dimension::kCurrent, 1},
    UnitEntry{"ampere", Dimension::kCurrent, 1},   UnitEntry{"amperes", Dimension::kCurrent, 1},
    UnitEntry{"ma", Dimension::kCurrent, 1e-3},    UnitEntry{"milliamp", Dimension::kCurrent, 1e-3},
    UnitEntry{"milliamps", Dimension::kCurrent, 1e-3}, UnitEntry{"milliampere", Dimension::kCurrent, 1e-3},
    UnitEntry{"v", Dimension::kVoltage, 1},        UnitEntry{"volt", Dimension::kVoltage, 1},
    UnitEntry{"volts", Dimension::kVoltage, 1},    UnitEntry{"mv", Dimension::kVoltage, 1e-3},
    UnitEntry{"millivolt", Dimension::kVoltage, 1e-3}, UnitEntry{"millivolts", Dimension::kVoltage, 1e-3},
    UnitEntry{"w", Dimension::kPower, 1},          UnitEntry{"watt", Dimension::kPower, 1},
    UnitEntry{"watts", Dimension::kPower, 1},      UnitEntry{"mw", Dimension::kPower, 1e-3},
    UnitEntry{"milliwatt", Dimension::kPower, 1e-3}, UnitEntry{"kw", Dimension::kPower, 1e3},
    UnitEntry{"kilowatt", Dimension::kPower, 1e3},
    // Clock layouts named as units: PEC's "Total Time (Hours in hh:mm:ss.xxx)",
    // Neware's "Time(h:min:s.ms)", and the clock Neware's unitless times hold.
    UnitEntry{"hh:mm:ss", Dimension::kTime, 1, true}, UnitEntry{"hh:mm:ss.xxx", Dimension::kTime, 1, true},
    UnitEntry{"hours in hh:mm:ss.xxx", Dimension::kTime, 1, true}, UnitEntry{"h:min:s.ms", Dimension::kTime, 1, true},
    UnitEntry{"h:mm:ss", Dimension::kTime, 1, true},
};

const UnitEntry* find_unit(std::string_view unit) {
  const std::string u = lower(trim_blanks(unit));
  for (const auto& e : kUnits) {
    if (e.name == u) return &e;
  }
  return nullptr;
}

// The names each quantity is found by (HeaderName::base), best first. "test"
// is Maccor's "Test (Sec)"; a name is taken only with a unit of its dimension,
// given or implied ("Amps", "Volts", "Watts" imply theirs).
struct RoleNames {
  Role role;
  std::vector<std::string_view> bases;
};
const std::vector<RoleNames>& role_names() {
  static const std::vector<RoleNames> names{
      {Role::kTime, {"testtime", "time", "test", "elapsedtime", "elapsed", "totaltime", "timestamp"}},
      {Role::kCurrent, {"batterycurrent", "current", "amps", "amp"}},
      {Role::kMotorCurrent, {"motorcurrent", "cyclercurrent"}},
      {Role::kVoltage, {"stringvoltage", "voltage", "volts", "volt", "terminalvoltage", "cellvoltage"}},
      {Role::kPower, {"power", "watts", "watt"}},
  };
  return names;
}

// A format's own names for a quantity, in place of the general ones: Neware's
// "Time" is the step's clock (its test time is "Total Time" or "Cumulative
// Time"); BioLogic names the current I, the voltage Ewe or Ecell, the power P.
const std::vector<std::string_view>* format_bases(Format f, Role role) {
  static const std::vector<std::string_view> neware_time{"totaltime", "cumulativetime"};
  static const std::vector<std::string_view> biologic_time{"time"}, biologic_current{"i"},
      biologic_voltage{"ewe", "ecell"}, biologic_power{"p"};
  if (f == Format::kNeware && role == Role::kTime) return &neware_time;
  if (f == Format::kBioLogic) {
    if (role == Role::kTime) return &biologic_time;
    if (role == Role::kCurrent) return &biologic_current;
    if (role == Role::kVoltage) return &biologic_voltage;
    if (role == Role::kPower) return &biologic_power;
  }
  return nullptr;
}

std::optional<std::string_view> implied_unit(std::string_view base) {
  if (base == "amps" || base == "amp") return "a";
  if (base == "volts" || base == "volt") return "v";
  if (base == "watts" || base == "watt") return "w";
  return std::nullopt;
}

// "pack3voltage" -> 3
std::optional<int> pack_number(std::string_view base) {
  if (base.size() < 12 || base.substr(0, 4) != "pack" || base.substr(base.size() - 7) != "voltage") return std::nullopt;
  const std::string_view digits = base.substr(4, base.size() - 11);
  if (digits.empty() || digits.size() > 1 || digits[0] < '1' || digits[0] > '8') return std::nullopt;
  return digits[0] - '0';
}

// Whose word a format's unit is, for the note: "Arbin's unit for Test_Time".
std::string_view format_owner(Format f) {
  switch (f) {
    case Format::kArbin: return "Arbin's";
    case Format::kMaccor: return "Maccor's";
    case Format::kNeware: return "Neware's";
    case Format::kNasaPlayback: return "the NASA playback layout's";
    default: return "the format's";
  }
}

// The unit a known format gives columns that name none (README.md cites where
// each comes from); no other column gets one.
std::optional<std::string_view> format_unit(Format f, Role role, std::string_view base) {
  if (f == Format::kArbin) {  // Arbin's export without units: Test_Time in s, Current in A, Voltage in V
    if (role == Role::kTime && base == "testtime") return "s";
    if (role == Role::kCurrent && base == "current") return "a";
    if (role == Role::kVoltage && base == "voltage") return "v";
  }
  if (f == Format::kNeware && role == Role::kTime && (base == "totaltime" || base == "cumulativetime")) {
    return "hh:mm:ss";  // Neware writes its test time as a clock, hours past 24 included
  }
  if (f == Format::kNasaPlayback) {
    if (role == Role::kTime && base == "timestamp") return "s";
    if (role == Role::kVoltage && base == "voltage") return "v";
    if (role == Role::kPower && base == "power") return "w";
  }
  if (f == Format::kMaccor) {  // TestTime (a clock or seconds), and the CSV export's bare Current, Voltage
    if (role == Role::kTime && base == "testtime") return "s";
    if (role == Role::kCurrent && base == "current") return "a";
    if (role == Role::kVoltage && base == "voltage") return "v";
  }
  return std::nullopt;
}

bool has_base(const std::vector<HeaderName>& names, std::string_view base) {
  return std::any_of(names.begin(), names.end(), [&](const HeaderName& n) { return n.base == base; });
}

std::optional<std::size_t> find_raw(const std::vector<HeaderName>& names, std::string_view raw) {
  const std::string want = lower(trim_blanks(raw));
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (lower(names[i].raw) == want) return i;
  }
  return std::nullopt;
}

// Columns whose base is one of the role's names, best name first. "test" is
// taken only with a unit of time ("Test (Sec)", not a column of step names),
// every name so when need_unit is set.
std::vector<std::size_t> candidates(const std::vector<HeaderName>& names, Role role, Format format,
                                    bool need_unit = false) {
  for (const auto& rn : role_names()) {
    if (rn.role != role) continue;
    const std::vector<std::string_view>* own = format_bases(format, role);
    for (std::string_view base : own ? *own : rn.bases) {
      std::vector<std::size_t> found;
      for (std::size_t i = 0; i < names.size(); ++i) {
        if (names[i].base != base) continue;
        const bool needs_unit = need_unit || base == "test";
        std::optional<std::string> unit = names[i].unit;
        if (!unit) {
          if (auto u = implied_unit(base)) unit = std::string(*u);
          if (auto u = format_unit(format, role, base)) unit = std::string(*u);
        }
        if (needs_unit && (!unit || !unit_scale(*unit, dimension_of(role)))) continue;
        found.push_back(i);
      }
      // BioLogic writes the mean current "<I>/mA" beside "I/mA" in some techniques: I is the current.
      if (format == Format::kBioLogic && found.size() > 1) {
        std::erase_if(found, [&](std::size_t i) { return !names[i].raw.empty() && names[i].raw.front() == '<'; });
      }
      if (!found.empty()) return found;
    }
  }
  return {};
}

// The unit as hilstand writes it: "A" for a, amp, ampere; "mA", "V", "s", ...
std::string symbol(std::string_view unit) {
  const UnitEntry* e = find_unit(unit);
  if (e == nullptr) return std::string(unit);
  static constexpr std::array<std::string_view, 4> base{"s", "A", "V", "W"};
  const std::string_view b = base[static_cast<std::size_t>(e->dimension)];
  if (e->dimension == Dimension::kTime) {
    return e->scale == 1e-3 ? "ms" : e->scale == 60 ? "min" : e->scale == 3600 ? "h" : "s";
  }
  std::string out = e->scale == 1e-3 ? "m" : e->scale == 1e3 ? "k" : "";  // (append: g++ 12's -Wrestrict)
  out.append(b);
  return out;
}

}  // namespace

std::string role_label(Role role, int pack) {
  switch (role) {
    case Role::kTime: return "time";
    case Role::kCurrent: return "current";
    case Role::kVoltage: return "voltage";
    case Role::kPower: return "power";
    case Role::kMotorCurrent: return "motor_current";
    case Role::kPackVoltage: return fmt::format("pack{}", pack);
  }
  return "?";
}

Dimension dimension_of(Role role) {
  switch (role) {
    case Role::kTime: return Dimension::kTime;
    case Role::kCurrent:
    case Role::kMotorCurrent: return Dimension::kCurrent;
    case Role::kVoltage:
    case Role::kPackVoltage: return Dimension::kVoltage;
    case Role::kPower: return Dimension::kPower;
  }
  return Dimension::kTime;
}

std::optional<double> unit_scale(std::string_view unit, Dimension d) {
  const UnitEntry* e = find_unit(unit);
  if (e == nullptr || e->dimension != d) return std::nullopt;
  return e->scale;
}

std::string units_of(Dimension d) {
  std::string out;
  for (const auto& e : kUnits) {
    if (e.dimension != d) continue;
    if (!out.empty()) out += ", ";
    out += e.name;
  }
  return out;
}

HeaderName parse_header_name(std::string_view field) {
  HeaderName h;
  field = trim_blanks(field);
  if (field.size() >= 2 && field.front() == '"' && field.back() == '"') field = trim_blanks(field.substr(1, field.size() - 2));
  h.raw = std::string(field);
  std::string_view name = field;
  // "Name(unit)", "Name (unit)", "Name[unit]"
  if (!name.empty() && (name.back() == ')' || name.back() == ']')) {
    const char open = name.back() == ')' ? '(' : '[';
    const std::size_t at = name.rfind(open);
    if (at != std::string_view::npos && at > 0) {
      h.unit = lower(trim_blanks(name.substr(at + 1, name.size() - at - 2)));
      name = trim_blanks(name.substr(0, at));
    }
  }
  // "Name / unit" (the Battery Data Format's labels)
  if (!h.unit) {
    const std::size_t slash = name.rfind(" / ");
    if (slash != std::string_view::npos) {
      h.unit = lower(trim_blanks(name.substr(slash + 3)));
      name = trim_blanks(name.substr(0, slash));
    }
  }
  // "name/unit" (BioLogic's "time/s", "Ewe/V", "I/mA"), when the part after the slash is a unit
  if (!h.unit) {
    const std::size_t slash = name.rfind('/');
    if (slash != std::string_view::npos && slash > 0 && find_unit(name.substr(slash + 1))) {
      h.unit = lower(trim_blanks(name.substr(slash + 1)));
      name = trim_blanks(name.substr(0, slash));
    }
  }
  // "name_unit": the last word after an underscore, when it is a unit
  if (!h.unit) {
    const std::size_t us = name.rfind('_');
    if (us != std::string_view::npos && us > 0 && find_unit(name.substr(us + 1))) {
      h.unit = lower(name.substr(us + 1));
      name = name.substr(0, us);
    }
  }
  h.base = letters_and_digits(name);
  return h;
}

std::string_view format_name(Format f) {
  switch (f) {
    case Format::kTable: return "table";
    case Format::kHilstand: return "hilstand";
    case Format::kBatteryDataFormat: return "Battery Data Format";
    case Format::kBatteryArchive: return "Battery Archive";
    case Format::kArbin: return "Arbin export";
    case Format::kMaccor: return "Maccor text export";
    case Format::kNeware: return "Neware BTS export";
    case Format::kBioLogic: return "BioLogic EC-Lab text export";
    case Format::kPec: return "PEC export";
    case Format::kNasaPlayback: return "NASA playback";
  }
  return "table";
}

char step_direction(std::string_view field) {
  const std::string f = lower(trim_blanks(field));
  if (f.find("dchg") != std::string::npos || f.find("dischrg") != std::string::npos ||
      f.find("discharge") != std::string::npos) {
    return 'D';
  }
  if (f.find("chg") != std::string::npos || f.find("charge") != std::string::npos) return 'C';
  if (f == "c") return 'C';
  if (f == "d") return 'D';
  return 0;
}

Format detect_format(const std::vector<HeaderName>& names, bool had_preamble) {
  auto raw = [&](std::string_view r) { return find_raw(names, r).has_value(); };
  auto base = [&](std::string_view b) { return has_base(names, b); };
  auto labelled = [&](std::string_view b) {  // "Name / unit", the Battery Data Format's labels
    return std::any_of(names.begin(), names.end(),
                       [&](const HeaderName& n) { return n.base == b && n.unit && n.raw.find(" / ") != std::string::npos; });
  };
  auto with_time_unit = [&](std::string_view b) {
    return std::any_of(names.begin(), names.end(), [&](const HeaderName& n) {
      return n.base == b && n.unit && unit_scale(*n.unit, Dimension::kTime);
    });
  };
  // The Battery Data Format's required columns, by machine name or label (any unit of time: "Test Time / h").
  if ((raw("test_time_second") && (raw("current_ampere") || raw("voltage_volt"))) ||
      (labelled("testtime") && (labelled("current") || labelled("voltage")))) {
    return Format::kBatteryDataFormat;
  }
  // BioLogic EC-Lab: "time/s" with "Ewe/V" or "Ecell/V", or its bookkeeping columns "mode", "ox/red".
  if (base("time") && (base("ewe") || base("ecell") || (raw("mode") && raw("ox/red")))) return Format::kBioLogic;
  // PEC: "Total Time (Hours in hh:mm:ss.xxx)" or "(Seconds)", beside "Cell ID" and "Instruction Name".
  if (base("totaltime") && (base("cellid") || base("instructionname") || base("loadontime"))) return Format::kPec;
  // Neware BTS: DataPoint and Step Type with the test time as "Total Time" or "Cumulative Time";
  // its other layout numbers rows "Record ID" and steps "Step ID".
  if ((base("datapoint") && base("steptype") && (base("totaltime") || base("cumulativetime"))) ||
      (base("recordid") && (base("stepid") || base("realtime")))) {
    return Format::kNeware;
  }
  // Battery Archive: Arbin-like names with units, no Data_Point or Step_Index, the cell's temperatures.
  if (with_time_unit("testtime") && base("cycleindex") && !base("datapoint") && !base("stepindex") &&
      (base("celltemperature") || base("environmenttemperature"))) {
    return Format::kBatteryArchive;
  }
  // Arbin: Test_Time(s) or "Test Time (s)" beside its bookkeeping columns; or, in the export without
  // units, Test_Time beside Data_Point and Step_Index or Cycle_Index.
  if (with_time_unit("testtime") && (base("datapoint") || base("stepindex") || base("cycleindex") || base("datetime"))) {
    return Format::kArbin;
  }
  if (base("testtime") && base("datapoint") && (base("stepindex") || base("cycleindex"))) return Format::kArbin;
  // Maccor: Rec# and Cyc# (text export) or Rec and "Cycle C" (CSV export).
  if (base("rec") || base("cyc") || base("cyclec") ||
      ((base("amps") || base("volts")) && (had_preamble || base("test") || base("testtime")))) {
    return Format::kMaccor;
  }
  if (raw("Timestamp") && (raw("power") || raw("voltage")) && !base("time")) return Format::kNasaPlayback;
  if (raw("time_s")) return Format::kHilstand;
  return Format::kTable;
}

std::optional<std::string> header_lacks(const std::vector<HeaderName>& names) {
  if (detect_format(names, false) == Format::kNeware && candidates(names, Role::kTime, Format::kNeware).empty()) {
    return std::string("a Neware BTS export of this layout (Record ID, Step ID, Realtime) gives each step's clock "
                       "and the date, but no test time (Total Time or Cumulative Time): export it with the test "
                       "time, or name a column of seconds from the start with --columns time=NAME:s");
  }
  return std::nullopt;
}

bool looks_like_header(const std::vector<HeaderName>& names, const std::vector<ColumnChoice>& choices) {
  bool time = false, other = false;
  for (const auto& c : choices) {
    if (!find_raw(names, c.column)) return false;
    if (c.role == Role::kTime) time = true;
    else other = true;
  }
  const Format f = detect_format(names, false);
  // A time column with its unit: a line of preamble that merely says "time" is no header.
  if (!time) time = !candidates(names, Role::kTime, f, true).empty();
  if (!other) {
    other = !candidates(names, Role::kCurrent, f).empty() || !candidates(names, Role::kVoltage, f).empty() ||
            !candidates(names, Role::kPower, f).empty() ||
            std::any_of(names.begin(), names.end(), [](const HeaderName& n) { return pack_number(n.base).has_value(); });
  }
  return time && other;
}

namespace {

// The sign of a discharge current in each format (README.md gives the sources),
// and the column that gives each row's sign where the file has one.
void sign_convention(Assignment& a, const std::vector<HeaderName>& names, Format format) {
  // The sign of a discharge current in each format (README.md gives the sources).
  switch (format) {
    case Format::kArbin:
      a.discharge = DischargeSign::kNegative;
      a.discharge_why = "Arbin's convention";
      break;
    case Format::kBatteryDataFormat:
      a.discharge = DischargeSign::kNegative;
      a.discharge_why = "the Battery Data Format's convention";
      break;
    case Format::kBatteryArchive:
      a.discharge = DischargeSign::kNegative;
      a.discharge_why = "Battery Archive's convention, Arbin's";
      break;
    case Format::kNeware:
      a.discharge = DischargeSign::kNegative;
      a.discharge_why = "Neware's convention";
      break;
    case Format::kBioLogic:
      a.discharge = DischargeSign::kNegative;
      a.discharge_why = "BioLogic's convention: I > 0 oxidises the working electrode, the cell's positive";
      break;
    case Format::kPec:
      a.discharge = DischargeSign::kNegative;
      a.discharge_why = "PEC's convention";
      break;
    case Format::kMaccor:
      a.discharge = DischargeSign::kPositive;
      a.discharge_why = "taken as given: a Maccor export gives the current without sign, and this one has no State "
                        "or MD column to give it; --discharge-negative if the file counts discharge negative";
      for (std::size_t i = 0; i < names.size(); ++i) {
        if (names[i].base == "md" || names[i].base == "state") a.mode_column = i;
      }
      break;
    case Format::kNasaPlayback:
      a.discharge = DischargeSign::kPositive;
      a.discharge_why = "the NASA playback files' convention";
      break;
    case Format::kHilstand:
      a.discharge = DischargeSign::kPositive;
      a.discharge_why = "hilstand's convention";
      break;
    case Format::kTable:
      a.discharge = DischargeSign::kPositive;
      a.discharge_why = "hilstand's convention, the file's format being unknown; --discharge-negative if the file "
                        "counts discharge negative";
      break;
  }
  // A column naming each step charge or discharge gives the sign where the
  // file has one (Maccor's State or MD; the Step Type of Neware and of the
  // Battery Data Format files that carry it).
  if (format == Format::kNeware || format == Format::kBatteryDataFormat) {
    for (std::size_t i = 0; i < names.size(); ++i) {
      if (names[i].base == "steptype") a.mode_column = i;
    }
  }
}

}  // namespace

namespace {

// What assign_columns reads from, and the columns it has taken so far.
struct Columns {
  const std::vector<HeaderName>& names;
  Format format;
  const std::vector<ColumnChoice>& choices;
  const std::string& path;
  std::int64_t header_line;
  std::string all;  // the header's names, for a message
  std::vector<bool> taken;
};

// Column `index` as the quantity `role`: its unit (the header's, else the one its name or
// its format implies) and the scale to hilstand's.
Assigned make_assigned(const Columns& cols, Role role, int pack, std::size_t index,
                       std::optional<std::string> unit_override, bool by_hand) {
  const Format format = cols.format;
  const HeaderName& n = cols.names[index];
  std::optional<std::string> unit = unit_override ? unit_override : n.unit;
  std::string unit_source = unit_override ? "as given" : n.unit ? "from the header" : "";
  if (!unit) {
    if (auto u = implied_unit(n.base)) {
      unit = std::string(*u);
      unit_source = fmt::format("as '{}' says", n.raw);
    } else if (auto f = format_unit(format, role, n.base)) {
      unit = std::string(*f);
      unit_source = fmt::format("{} unit for {}", format_owner(format), n.raw);
    }
  }
  const Dimension d = dimension_of(role);
  if (!unit) {
    throw InputError(cols.path, cols.header_line,
                     fmt::format("column '{}' ({}) gives no unit: name it with one, e.g. {}, or give --columns "
                                 "{}={}:UNIT ({})",
                                 excerpt(n.raw), role_label(role, pack),
                                 d == Dimension::kTime      ? "time_s or Test_Time(s)"
                                 : d == Dimension::kCurrent ? "current_a or Current(mA)"
                                 : d == Dimension::kVoltage ? "voltage_v or Voltage(V)"
                                                            : "power_w or Power(W)",
                                 role_label(role, pack), excerpt(n.raw), units_of(d)));
  }
  const auto scale = unit_scale(*unit, d);
  if (!scale) {
    throw InputError(cols.path, cols.header_line,
                     fmt::format("column '{}' ({}): '{}' is not a unit of {} (known: {})", excerpt(n.raw),
                                 role_label(role, pack), excerpt(*unit), role_label(role, pack), units_of(d)));
  }
  Assigned a;
  a.role = role;
  a.pack = pack;
  a.index = index;
  a.scale = *scale;
  a.clock = find_unit(*unit)->clock;
  a.note = fmt::format("{}: column '{}' ({}), in {} ({})", role_label(role, pack), n.raw,
                       by_hand ? "chosen with --columns" : "found by name", symbol(*unit), unit_source);
  return a;
}

std::optional<Assigned> pick_column(Columns& cols, Role role, bool required) {
  const std::vector<HeaderName>& names = cols.names;
  const std::string& path = cols.path;
  const std::int64_t header_line = cols.header_line;
  std::vector<bool>& taken = cols.taken;
  for (const auto& c : cols.choices) {
    if (c.role != role) continue;
    const auto i = find_raw(names, c.column);
    if (!i) {
      throw InputError(path, header_line,
                       fmt::format("--columns {}={}: no such column in the header (it has: {})", role_label(role, 0),
                                   excerpt(c.column), cols.all));
    }
    taken[*i] = true;
    return make_assigned(cols, role, 0, *i, c.unit, true);
  }
  std::vector<std::size_t> found = candidates(names, role, cols.format);
  found.erase(std::remove_if(found.begin(), found.end(), [&](std::size_t i) { return taken[i]; }), found.end());
  if (found.size() > 1) {
    std::vector<std::string> which;
    for (auto i : found) which.push_back(fmt::format("'{}'", names[i].raw));
    throw InputError(path, header_line,
                     fmt::format("{} columns could be the {}: {}; choose one with --columns {}=NAME",
                                 found.size(), role_label(role, 0), fmt::join(which, ", "), role_label(role, 0)));
  }
  if (found.empty()) {
    if (required) {
      throw InputError(path, header_line,
                       fmt::format("no {} column (it has: {}); name one with --columns {}=NAME", role_label(role, 0),
                                   cols.all, role_label(role, 0)));
    }
    return std::nullopt;
  }
  taken[found[0]] = true;
  return make_assigned(cols, role, 0, found[0], std::nullopt, false);
}

// Pack `pack`'s voltage column, chosen by hand or found by name; none where
// the header has no such column.
std::optional<Assigned> pick_pack(Columns& cols, int pack) {
  const std::vector<HeaderName>& names = cols.names;
  const std::string& path = cols.path;
  const std::int64_t header_line = cols.header_line;
  std::vector<bool>& taken = cols.taken;
  std::optional<std::size_t> index;
  std::optional<std::string> unit;
  bool by_hand = false;
  for (const auto& c : cols.choices) {
    if (c.role == Role::kPackVoltage && c.pack == pack) {
      index = find_raw(names, c.column);
      if (!index) {
        throw InputError(path, header_line,
                         fmt::format("--columns pack{}={}: no such column in the header (it has: {})", pack,
                                     excerpt(c.column), cols.all));
      }
      unit = c.unit;
      by_hand = true;
    }
  }
  if (!index) {
    for (std::size_t i = 0; i < names.size(); ++i) {
      if (pack_number(names[i].base) == pack && !taken[i]) {
        if (index) {
          throw InputError(path, header_line,
                           fmt::format("two columns could be pack {}'s voltage: '{}' and '{}'; choose one with "
                                       "--columns pack{}=NAME",
                                       pack, names[*index].raw, names[i].raw, pack));
        }
        index = i;
      }
    }
  }
  if (!index) return std::nullopt;
  taken[*index] = true;
  return make_assigned(cols, Role::kPackVoltage, pack, *index, unit, by_hand);
}

}  // namespace

Assignment assign_columns(const std::vector<HeaderName>& names, Format format, const std::vector<ColumnChoice>& choices,
                          const std::string& path, std::int64_t header_line) {
  std::vector<std::string> raw;
  for (const auto& n : names) raw.push_back(n.raw);
  Columns cols{names, format, choices, path, header_line, excerpt(fmt::format("{}", fmt::join(raw, ", ")), 300),
               std::vector<bool>(names.size(), false)};

  Assignment a;
  a.time = *pick_column(cols, Role::kTime, true);
  a.current = pick_column(cols, Role::kCurrent, false);
  a.motor_current = pick_column(cols, Role::kMotorCurrent, false);
  a.voltage = pick_column(cols, Role::kVoltage, false);
  a.power = pick_column(cols, Role::kPower, false);
  for (int pack = 1; pack <= 8; ++pack) {
    std::optional<Assigned> p = pick_pack(cols, pack);
    if (!p) break;  // packs are numbered from 1 without a gap
    a.packs.push_back(std::move(*p));
  }

  sign_convention(a, names, format);
  return a;
}

}  // namespace hilstand::data
