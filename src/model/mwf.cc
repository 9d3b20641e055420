#include "model/mwf.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <iterator>
#include <optional>

namespace hilstand::mwf {
namespace {

// Currents closer than this are one segment: below any cycler's resolution.
constexpr double kSameCurrentA = 1e-6;

constexpr std::array<const char*, 12> kFieldNames = {
    "state",    "control mode",   "value",     "limit mode",  "limit value",  "duration",
    "end mode", "end operation", "end value", "report mode", "report value", "range"};

bool empty_field(std::string_view s) { return s.empty() || s == "_"; }

std::optional<double> parse_number(std::string_view s) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  double out = 0;
  const auto* end = s.data() + s.size();
  auto [p, ec] = std::from_chars(s.data(), end, out);
  if (ec != std::errc() || p != end || !std::isfinite(out)) return std::nullopt;
  return out;
}

// v to 1 / per_unit: a quotient of two exact integers, so 0.3 s stays the double nearest 0.3.
double round_to(double v, double per_unit) { return std::round(v * per_unit) / per_unit; }

void append_number(std::string& out, double v) {
  std::array<char, 400> buf{};
  if (v == 0) v = 0;  // never "-0"
  auto [p, ec] = std::to_chars(buf.data(), buf.data() + buf.size(), v, std::chars_format::fixed);
  out.append(buf.data(), ec == std::errc() ? p : buf.data());
}

void append_letter(std::string& out, char c) {
  if (c == kEmpty) {
    out += '_';
  } else {
    out += c;
  }
}

// One line's fields read into a row; problems go to `error(field, what)`.
class RowReader {
 public:
  RowReader(const std::vector<std::string_view>& f, std::size_t line_no, std::vector<std::string>& errors)
      : f_(f), line_no_(line_no), errors_(errors) {}

  bool read(WaveformRow& r) {
    // A state not read leaves the default 'R': the checks that depend on it wait for a state that was.
    const bool state_read = letter(0, "CDR", r.state, false);
    if (f_[1] == "V" || f_[1] == "R" || f_[1] == "W") {
      error(1, fmt::format("\"{}\" control is not played here: hilstand plays current (I) and power (P) rows", f_[1]));
    } else {
      letter(1, "IP", r.control, false);
    }
    number(2, r.value, false);
    if (r.value < 0) error(2, fmt::format("{} is negative (the state, C or D, gives the direction)", f_[2]));
    if (state_read && r.state == 'R' && r.value != 0) {
      error(2, fmt::format("a rest row (R) carries no current or power, not {}", f_[2]));
    }
    read_limit(r);
    number(5, r.duration_s, false);
    if (!(r.duration_s > 0)) error(5, fmt::format("a duration of {} s is not positive", f_[5]));
    read_end(r);
    letter(9, "T", r.report_mode, true);
    if (number(10, r.report_value, r.report_mode == kEmpty) && r.report_mode != kEmpty && !(r.report_value > 0)) {
      error(10, fmt::format("a report every {} s is not positive", f_[10]));
    }
    if (r.report_mode == kEmpty && !empty_field(f_[10])) error(10, "a report value without a report mode");
    letter(11, "A1234", r.range, true);
    check_voltage_limit(r);
    return ok_;
  }

 private:
  void error(std::size_t field, std::string what) {
    errors_.push_back(fmt::format("line {}, field {} ({}): {}", line_no_, field + 1, kFieldNames[field], what));
    ok_ = false;
  }
  // Empty is kEmpty when allowed.
  bool letter(std::size_t field, std::string_view allowed, char& to, bool may_be_empty) {
    const std::string_view s = f_[field];
    if (may_be_empty && empty_field(s)) {
      to = kEmpty;
      return true;
    }
    if (s.size() != 1 || allowed.find(s[0]) == std::string_view::npos) {
      error(field, fmt::format("\"{}\" is not one of {}{}", s, fmt::join(allowed, ", "), may_be_empty ? " or _" : ""));
      return false;
    }
    to = s[0];
    return true;
  }
  // An empty field, when allowed, leaves `to` at 0 and returns false.
  bool number(std::size_t field, double& to, bool may_be_empty) {
    const std::string_view s = f_[field];
    if (may_be_empty && empty_field(s)) {
      to = 0;
      return false;
    }
    const auto v = parse_number(s);
    if (!v) {
      error(field, fmt::format("\"{}\" is not a number", s));
      return false;
    }
    to = *v;
    return true;
  }
  void read_limit(WaveformRow& r) {
    if (!letter(3, "VIPR", r.limit_mode, true)) return;
    if (r.limit_mode == kEmpty) {
      r.limit_value = 0;
      if (!empty_field(f_[4])) error(4, "a limit value without a limit mode");
      return;
    }
    if (empty_field(f_[4])) return error(4, fmt::format("limit mode {} needs a value", r.limit_mode));
    if (number(4, r.limit_value, false) && r.limit_mode != 'V' && !(r.limit_value > 0)) {
      error(4, fmt::format("a {} limit of {} is not positive", r.limit_mode, f_[4]));
    }
  }
  void read_end(WaveformRow& r) {
    const bool none = empty_field(f_[6]) && empty_field(f_[7]) && empty_field(f_[8]);
    if (none) {
      r.end_mode = kEmpty;
      r.end_operation.clear();
      r.end_value = 0;
      return;
    }
    if (f_[6].size() == 1 && std::string_view("IPTR").find(f_[6][0]) != std::string_view::npos) {
      error(6, fmt::format("\"{}\" end condition is not played here: hilstand ends a step on voltage (V) only", f_[6]));
    } else {
      letter(6, "V", r.end_mode, false);
    }
    if (f_[7] != "<=" && f_[7] != ">=") {
      error(7, fmt::format("\"{}\" is not <= or >=", f_[7]));
    } else {
      r.end_operation = std::string(f_[7]);
    }
    number(8, r.end_value, false);
  }
  // A voltage limit holds the voltage (a constant-voltage phase) once reached:
  // honoured only where the row's end condition on the same voltage comes first.
  void check_voltage_limit(const WaveformRow& r) {
    if (!ok_ || r.limit_mode != 'V' || r.state == 'R') return;
    const bool discharge = r.state == 'D';
    const bool end_first = r.end_mode == 'V' && (discharge ? r.end_operation == "<=" && r.end_value >= r.limit_value
                                                           : r.end_operation == ">=" && r.end_value <= r.limit_value);
    if (end_first) return;
    error(4, fmt::format("a {} row held at a voltage limit of {} V before its end condition{} is a constant-voltage "
                         "hold, which hilstand does not play (end the row {} {} V or leave the limit empty)",
                         discharge ? "discharge" : "charge", f_[4],
                         r.end_mode == kEmpty ? std::string(" (none)") : fmt::format(" (V {} {})", f_[7], f_[8]),
                         discharge ? "<=" : ">=", f_[4]));
  }

  const std::vector<std::string_view>& f_;
  std::size_t line_no_;
  std::vector<std::string>& errors_;
  bool ok_ = true;
};

}  // namespace

double WaveformRow::current_a(double voltage_v) const {
  if (state == 'R') return 0.0;
  double i_a = value;
  if (control == 'P') i_a = voltage_v > 0 ? value / voltage_v : 0.0;
  if (limit_mode == 'I') i_a = std::min(i_a, limit_value);
  if (limit_mode == 'P' && voltage_v > 0) i_a = std::min(i_a, limit_value / voltage_v);
  if (limit_mode == 'R' && limit_value > 0) i_a = std::min(i_a, std::max(voltage_v, 0.0) / limit_value);
  return state == 'D' ? i_a : -i_a;
}

ParsedWaveform parse_waveform(std::string_view text) {
  ParsedWaveform out;
  std::size_t line_no = 0;
  std::vector<std::string_view> f;
  while (!text.empty()) {
    ++line_no;
    const std::size_t eol = text.find('\n');
    std::string_view line = text.substr(0, eol);
    text = eol == std::string_view::npos ? std::string_view() : text.substr(eol + 1);
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.find_first_not_of(" \t") == std::string_view::npos) continue;
    f.clear();
    for (std::size_t start = 0;;) {
      const std::size_t tab = line.find('\t', start);
      std::string_view field = line.substr(start, tab == std::string_view::npos ? std::string_view::npos : tab - start);
      while (!field.empty() && field.front() == ' ') field.remove_prefix(1);
      while (!field.empty() && field.back() == ' ') field.remove_suffix(1);
      f.push_back(field);
      if (tab == std::string_view::npos) break;
      start = tab + 1;
    }
    if (f.size() != 12) {
      out.errors.push_back(fmt::format("line {}: {} tab-separated fields, 12 expected", line_no, f.size()));
      continue;
    }
    WaveformRow r;
    if (RowReader(f, line_no, out.errors).read(r)) out.rows.push_back(std::move(r));
  }
  if (out.rows.empty() && out.errors.empty()) out.errors.push_back("the waveform has no rows");
  return out;
}

std::string format_waveform(const std::vector<WaveformRow>& rows) {
  std::string out;
  out.reserve(rows.size() * 48);
  for (const WaveformRow& r : rows) {
    append_letter(out, r.state);
    out += '\t';
    append_letter(out, r.control);
    out += '\t';
    append_number(out, r.value);
    out += '\t';
    append_letter(out, r.limit_mode);
    out += '\t';
    if (r.limit_mode == kEmpty) {
      out += '_';
    } else {
      append_number(out, r.limit_value);
    }
    out += '\t';
    append_number(out, r.duration_s);
    out += '\t';
    if (r.end_mode == kEmpty) {
      out += "_\t_\t_";
    } else {
      append_letter(out, r.end_mode);
      out += '\t';
      out += r.end_operation;
      out += '\t';
      append_number(out, r.end_value);
    }
    out += '\t';
    append_letter(out, r.report_mode);
    out += '\t';
    if (r.report_mode == kEmpty) {
      out += '_';
    } else {
      append_number(out, r.report_value);
    }
    out += '\t';
    append_letter(out, r.range);
    out += "\r\n";
  }
  return out;
}

double waveform_duration_s(const std::vector<WaveformRow>& rows) {
  double t = 0;
  for (const auto& r : rows) t += r.duration_s;
  return t;
}

namespace {

WaveformRow row_for(double current_a, double duration_s, const WaveformEnds& ends) {
  WaveformRow r;
  r.duration_s = round_to(duration_s, 1e4);
  r.report_value = ends.report_s;
  r.value = round_to(std::abs(current_a), 1e4);
  if (r.value > 0 && current_a > 0) {
    r.state = 'D';
    r.limit_value = ends.discharge_limit_v;
    r.end_operation = "<=";
    r.end_value = ends.discharge_end_v;
  } else if (r.value > 0 && current_a < 0) {
    r.state = 'C';
    r.limit_value = ends.charge_limit_v;
    r.end_operation = ">=";
    r.end_value = ends.charge_end_v;
  } else {
    // A rest row still ends at the cut-off: the packs may sag under a parasitic load.
    r.state = 'R';
    r.value = 0;
    r.limit_value = ends.discharge_limit_v;
    r.end_operation = "<=";
    r.end_value = ends.discharge_end_v;
  }
  return r;
}

}  // namespace

std::vector<WaveformRow> waveform_rows(const std::vector<double>& current_a, double tick_s, const WaveformEnds& ends) {
  std::vector<WaveformRow> rows;
  std::size_t i = 0;
  while (i < current_a.size()) {
    std::size_t j = i + 1;
    while (j < current_a.size() && std::abs(current_a[j] - current_a[i]) <= kSameCurrentA) ++j;
    rows.push_back(row_for(current_a[i], static_cast<double>(j - i) * tick_s, ends));
    i = j;
  }
  return rows;
}

std::vector<std::string> check_waveform(const std::vector<WaveformRow>& rows, std::string_view name,
                                        const WaveformLimits& limits) {
  std::vector<std::string> problems;
  if (name.empty() || name.size() > limits.max_name_chars) {
    problems.push_back(fmt::format("waveform name \"{}\" has {} characters; the cycler takes 1 to {}", name,
                                   name.size(), limits.max_name_chars));
  }
  for (char c : name) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-')) {
      problems.push_back(fmt::format("waveform name \"{}\": only letters, digits, '_' and '-' make a safe file name on "
                                     "the tester",
                                     name));
      break;
    }
  }
  if (rows.empty()) problems.push_back("the waveform has no rows");
  if (rows.size() > limits.max_rows) {
    problems.push_back(fmt::format("the waveform has {} rows; the cycler takes at most {} (merge constant stretches "
                                   "of the profile, or shorten it)",
                                   rows.size(), limits.max_rows));
  }
  // One problem of each kind is enough to say what to fix.
  bool current_said = false, power_said = false, duration_said = false;
  for (std::size_t k = 0; k < rows.size(); ++k) {
    const WaveformRow& r = rows[k];
    const bool power = r.control == 'P';
    bool& said = power ? power_said : current_said;
    const double max = power ? limits.max_power_w : limits.max_current_a;
    if (!said && !(r.value >= 0 && r.value <= max)) {
      problems.push_back(fmt::format("row {}: {:.3f} {} is outside the channel's range 0..{:g} {}", k + 1, r.value,
                                     power ? "W" : "A", max, power ? "W" : "A"));
      said = true;
    }
    if (!duration_said && !(r.duration_s >= limits.min_duration_s - 1e-9)) {
      problems.push_back(fmt::format("row {}: a duration of {:g} s is shorter than the cycler's {:g} s tick", k + 1,
                                     r.duration_s, limits.min_duration_s));
      duration_said = true;
    }
  }
  return problems;
}

std::string waveform_name(std::string_view mwf_text) {
  std::uint64_t h = 14695981039346656037ull;  // FNV-1a, 64 bit
  for (unsigned char c : mwf_text) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return fmt::format("HS{:016X}", h);
}

bool is_waveform_path(std::string_view path) {
  if (path.size() < 4) return false;
  std::string ext(path.substr(path.size() - 4));
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return std::tolower(c); });
  return ext == ".mwf";
}

}  // namespace hilstand::mwf
