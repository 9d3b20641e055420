#include "data/recording.h"

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <fstream>
#include <functional>
#include <istream>
#include <utility>

#include "common/error.h"
#include "common/fields.h"
#include "data/header.h"

namespace hilstand::data {
namespace {

constexpr std::size_t kHeaderSearchLines = 200;  // a Maccor export's preamble is a dozen lines
constexpr std::size_t kMaxProblems = 10;

// A time as a number of seconds, or a clock: hh:mm:ss[.f], with days before
// it as "d hh:mm:ss" or "d.hh:mm:ss" (how Maccor and Arbin print long tests).
std::optional<double> parse_time(std::string_view field) {
  if (auto v = parse_number(field)) return v;
  field = trim_blanks(field);
  double days = 0;
  const std::size_t colon = field.find(':');
  if (colon == std::string_view::npos) return std::nullopt;
  const std::size_t day_end = field.find_first_of(" .", 0);
  if (day_end != std::string_view::npos && day_end < colon) {
    std::string_view day = field.substr(0, day_end);
    if (!day.empty() && (day.back() == 'd' || day.back() == 'D')) day.remove_suffix(1);  // Maccor's "0d 00:00:5.05"
    const auto d = parse_number(day);
    if (!d || *d < 0 || *d != std::floor(*d)) return std::nullopt;
    days = *d;
    field = trim_blanks(field.substr(day_end + 1));
  }
  std::array<double, 3> parts{};
  std::size_t n = 0, start = 0;
  while (n < 3) {
    const std::size_t pos = field.find(':', start);
    const auto v = parse_number(field.substr(start, pos == std::string_view::npos ? std::string_view::npos : pos - start));
    if (!v || *v < 0) return std::nullopt;
    parts[n++] = *v;
    if (pos == std::string_view::npos) break;
    start = pos + 1;
  }
  if (n != 3 || parts[1] >= 60 || parts[2] >= 60) return std::nullopt;
  return days * 86400 + parts[0] * 3600 + parts[1] * 60 + parts[2];
}

// The separator of a header line, checked against the next data line: a file
// whose header mixes tabs and blanks (NASA's playback files) is split on
// blanks when that gives the header and the row the same number of fields.
Separator choose_separator(std::string_view header, std::string_view next_row) {
  if (header.find(',') != std::string_view::npos) return Separator::kComma;
  if (header.find('\t') == std::string_view::npos) return Separator::kBlanks;
  std::vector<std::string_view> h, r;
  split_fields(header, Separator::kTab, h);
  split_fields(next_row, Separator::kTab, r);
  if (next_row.empty() || h.size() == r.size()) return Separator::kTab;
  split_fields(header, Separator::kBlanks, h);
  split_fields(next_row, Separator::kBlanks, r);
  return h.size() == r.size() ? Separator::kBlanks : Separator::kTab;
}

// "EC-Lab ASCII FILE" then "Nb header lines : N": the header's line, N.
std::optional<std::int64_t> biologic_header_line(std::string_view text) {
  if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);
  if (text.substr(0, 17) != "EC-Lab ASCII FILE") return std::nullopt;
  const std::size_t at = text.find("Nb header lines");
  if (at == std::string_view::npos || at > 200) return std::nullopt;
  const std::size_t colon = text.find(':', at);
  const std::size_t end = text.find('\n', at);
  if (colon == std::string_view::npos || colon > end) return std::nullopt;
  const auto n = parse_number(text.substr(colon + 1, end - colon - 1));
  if (!n || *n < 1 || *n != std::floor(*n)) return std::nullopt;
  return static_cast<std::int64_t>(*n);
}

struct Line {
  std::string_view text;  // trimmed; valid until the next call to Lines::next or Lines::head
  std::int64_t number = 0;
};

// The lines of a text in memory, or of a stream read a block at a time: a
// stream's memory is a block and the line being read, whatever its length,
// except that everything from the start is kept until release_head() (the
// header search reads the first lines again to name what they lack).
class Lines {
 public:
  explicit Lines(std::string_view text) : text_(text) { skip_byte_order_mark(); }
  Lines(std::istream& in, std::string path) : in_(&in), path_(std::move(path)) {
    fill();
    skip_byte_order_mark();
  }
  // The next line that is neither blank nor a '#' comment.
  std::optional<Line> next() {
    while (pos_ <= text_.size()) {
      const std::size_t end = text_.find('\n', pos_);
      if (end == std::string_view::npos && in_ != nullptr && !at_end_) {
        fill();
        continue;
      }
      const std::string_view line =
          text_.substr(pos_, end == std::string_view::npos ? std::string_view::npos : end - pos_);
      pos_ = end == std::string_view::npos ? text_.size() + 1 : end + 1;
      ++number_;
      const std::string_view content = trim_blanks(line);
      if (content.empty() || content.front() == '#') continue;
      return Line{content, number_};
    }
    return std::nullopt;
  }
  // The text from the start, at least `bytes` of it where the text is that long.
  std::string_view head(std::size_t bytes) {
    while (in_ != nullptr && !at_end_ && buffer_.size() < bytes) fill();
    return in_ != nullptr ? std::string_view(buffer_) : text_;
  }
  void release_head() { keep_head_ = false; }

 private:
  static constexpr std::size_t kBlock = std::size_t{1} << 20;

  void skip_byte_order_mark() {
    if (text_.substr(0, 3) == "\xEF\xBB\xBF") pos_ = 3;
  }
  // Another block of the stream after what is unread (and the head, while it is kept).
  void fill() {
    if (!keep_head_ && pos_ > 0) {
      buffer_.erase(0, std::min(pos_, buffer_.size()));
      pos_ = 0;
    }
    const std::size_t had = buffer_.size();
    buffer_.resize(had + kBlock);
    in_->read(buffer_.data() + had, static_cast<std::streamsize>(kBlock));
    const auto got = static_cast<std::size_t>(in_->gcount());
    buffer_.resize(had + got);
    if (in_->bad()) throw InputError(path_, 0, "read error");
    if (got < kBlock) at_end_ = true;
    text_ = buffer_;
  }

  std::istream* in_ = nullptr;
  std::string path_;  // for a read error
  std::string buffer_;
  std::string_view text_;
  std::size_t pos_ = 0;
  bool keep_head_ = true;
  bool at_end_ = false;
  std::int64_t number_ = 0;
};

// One column the reader fills: where it is, how to turn a field into the value.
struct Used {
  Role role = Role::kTime;
  int pack = 0;
  std::size_t index = 0;
  std::string name;
  double scale = 1;
  bool clock = false;
  std::vector<double>* out = nullptr;
};

// How a row's current, motor current and power get hilstand's sign.
struct RowSign {
  double current_sign = 1;     // -1 where the file counts discharge negative
  bool use_mode = false;       // each row's step (mode column) gives the sign
  std::size_t mode_col = 0;
  bool signed_format = false;  // the file's own sign is its format's: count the rows the step contradicts
};

// The used columns of one row, in hilstand's units and sign, into `values`;
// false, with `what` is wrong, for a bad field.
bool row_values(const std::vector<std::string_view>& fields, const std::vector<Used>& used, const RowSign& sign,
                std::vector<double>& values, std::size_t& sign_disagreements, std::string& what) {
  for (std::size_t u = 0; u < used.size(); ++u) {
    const std::string_view f = fields[used[u].index];
    if (used[u].clock && f.find(':') == std::string_view::npos) {
      what = fmt::format("column '{}': '{}' is not a clock (hh:mm:ss), as its unit says", excerpt(used[u].name),
                         excerpt(f));
      return false;
    }
    const auto v = used[u].role == Role::kTime ? parse_time(f) : parse_number(f);
    if (!v || !std::isfinite(*v)) {
      what = f.empty() ? fmt::format("column '{}' is empty", excerpt(used[u].name))
                       : fmt::format("column '{}': '{}' is not a finite number", excerpt(used[u].name), excerpt(f));
      return false;
    }
    values[u] = *v * used[u].scale;
    const bool signed_quantity =
        used[u].role == Role::kCurrent || used[u].role == Role::kMotorCurrent || used[u].role == Role::kPower;
    if (!signed_quantity) continue;
    values[u] *= sign.current_sign;
    if (sign.use_mode) {
      const char m = step_direction(fields[sign.mode_col]);
      const double was = values[u];
      if (m == 'C') values[u] = -std::abs(values[u]);
      if (m == 'D') values[u] = std::abs(values[u]);
      if (sign.signed_format && was != values[u] && used[u].role == Role::kCurrent) ++sign_disagreements;
    }
  }
  return true;
}

bool same_name(std::string_view a, std::string_view b) {  // as header.cc's find_raw: case aside
  return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin(), [](char x, char y) {
           return std::tolower(static_cast<unsigned char>(x)) == std::tolower(static_cast<unsigned char>(y));
         });
}

std::string names_list(const std::vector<std::string>& names) {
  return excerpt(fmt::format("{}", fmt::join(names, ", ")), 300);
}

}  // namespace

std::vector<ColumnChoice> parse_column_choices(std::string_view spec, std::string_view option) {
  std::vector<ColumnChoice> out;
  std::size_t start = 0;
  while (start <= spec.size()) {
    const std::size_t comma = spec.find(',', start);
    const std::string_view item =
        trim_blanks(spec.substr(start, comma == std::string_view::npos ? std::string_view::npos : comma - start));
    start = comma == std::string_view::npos ? spec.size() + 1 : comma + 1;
    if (item.empty()) continue;
    const std::size_t eq = item.find('=');
    if (eq == std::string_view::npos || eq == 0 || eq + 1 == item.size()) {
      throw InputError(fmt::format("{} '{}': expected role=column or role=column:unit (roles: time, current, "
                                   "voltage, power, motor_current, pack1 .. pack8)",
                                   option, excerpt(item)));
    }
    ColumnChoice c;
    const std::string_view role = trim_blanks(item.substr(0, eq));
    std::string_view column = trim_blanks(item.substr(eq + 1));
    if (role == "time") c.role = Role::kTime;
    else if (role == "current") c.role = Role::kCurrent;
    else if (role == "voltage") c.role = Role::kVoltage;
    else if (role == "power") c.role = Role::kPower;
    else if (role == "motor_current") c.role = Role::kMotorCurrent;
    else if (role.size() >= 5 && role.substr(0, 4) == "pack" && parse_number(role.substr(4)) &&
             *parse_number(role.substr(4)) >= 1 && *parse_number(role.substr(4)) <= 8 &&
             std::floor(*parse_number(role.substr(4))) == *parse_number(role.substr(4))) {
      c.role = Role::kPackVoltage;
      c.pack = static_cast<int>(*parse_number(role.substr(4)));
    } else {
      throw InputError(fmt::format("{} '{}': unknown role '{}' (roles: time, current, voltage, power, "
                                   "motor_current, pack1 .. pack8)",
                                   option, excerpt(item), excerpt(role)));
    }
    const std::size_t colon = column.rfind(':');
    if (colon != std::string_view::npos) {
      const std::string unit(trim_blanks(column.substr(colon + 1)));
      if (!unit_scale(unit, dimension_of(c.role))) {
        throw InputError(fmt::format("{} '{}': '{}' is not a unit of {} ({})", option, excerpt(item), excerpt(unit),
                                     role_label(c.role, c.pack), units_of(dimension_of(c.role))));
      }
      c.unit = unit;
      column = trim_blanks(column.substr(0, colon));
    }
    c.column = std::string(column);
    for (const auto& o : out) {
      if (o.role == c.role && o.pack == c.pack) {
        throw InputError(fmt::format("{}: {} is chosen twice", option, role_label(c.role, c.pack)));
      }
    }
    out.push_back(std::move(c));
  }
  return out;
}

namespace {

// The header: the first line that names the columns asked for, or one that
// has a time and a current, voltage or power column; `lines` is left after it.
// Throws InputError saying what was looked for, or what a recognised
// format's header lacks. Returns the header's text and line, and how many
// lines came before it in `skipped_out`.
std::pair<std::string, std::int64_t> find_header(Lines& lines, const std::string& path, const ReadOptions& options,
                                                 std::size_t& skipped_out) {
  std::vector<std::string_view> fields;
  std::vector<HeaderName> names;
  std::size_t skipped = 0;
  // A BioLogic EC-Lab text export says on its second line where the header is
  // ("Nb header lines : 54": the header is line 54), however long its preamble.
  const std::optional<std::int64_t> stated_header = biologic_header_line(lines.head(4096));
  std::optional<std::pair<std::int64_t, std::string>> lacking;  // a known format's header that cannot be read
  const std::size_t search_lines =
      std::max<std::size_t>(kHeaderSearchLines, static_cast<std::size_t>(stated_header.value_or(0)));
  for (std::size_t n = 0; n < search_lines; ++n) {
    auto line = lines.next();
    if (!line) break;
    if (stated_header && line->number < *stated_header) {
      ++skipped;
      continue;
    }
    // The separator is settled with the line after, when this one looks like the header.
    for (Separator s : {Separator::kTab, Separator::kComma, Separator::kBlanks}) {
      if (s == Separator::kTab && line->text.find('\t') == std::string_view::npos) continue;
      if (s == Separator::kComma && line->text.find(',') == std::string_view::npos) continue;
      split_fields(line->text, s, fields);
      names.clear();
      for (auto f : fields) names.push_back(parse_header_name(f));
      if (looks_like_header(names, options.columns)) {
        skipped_out = skipped;
        return {std::string(line->text), line->number};
      }
      if (!lacking && options.columns.empty()) {
        if (auto why = header_lacks(names)) lacking = std::make_pair(line->number, *why);
      }
    }
    ++skipped;
  }
  if (!options.columns.empty()) {
    // Name the columns asked for that no line has.
    std::vector<std::string> missing;
    for (const auto& c : options.columns) {
      Lines again(lines.head(0));
      bool seen = false;
      for (std::size_t n = 0; n < kHeaderSearchLines && !seen; ++n) {
        auto line = again.next();
        if (!line) break;
        for (Separator s : {Separator::kTab, Separator::kComma, Separator::kBlanks}) {
          split_fields(line->text, s, fields);
          for (auto f : fields) seen = seen || same_name(parse_header_name(f).raw, c.column);
        }
      }
      if (!seen) missing.push_back(fmt::format("'{}'", excerpt(c.column)));
    }
    if (!missing.empty()) {
      throw InputError(path, 0,
                       fmt::format("--columns: no line of the first {} names {}", kHeaderSearchLines,
                                   fmt::join(missing, ", ")));
    }
  }
  if (lacking) throw InputError(path, lacking->first, lacking->second);
  const std::string wanted =
      options.columns.empty()
          ? "a time column with its unit (time_s, Test_Time(s), test_time_second, ...) and a current, voltage or "
            "power column"
          : "every column given with --columns";
  throw InputError(path, 0,
                   fmt::format("no header line found in the first {} lines: expected {}; README.md in "
                               "src/data lists the names hilstand knows, and --columns names others",
                               kHeaderSearchLines, wanted));
}

}  // namespace

namespace {

// The columns the reader fills, each noted in `rec`: the time, then the
// other quantities the header has.
std::vector<Used> use_columns(const Assignment& a, const std::vector<HeaderName>& names, Recording& rec) {
  std::vector<Used> used;
  auto use = [&](const Assigned& col, std::vector<double>* out) {
    used.push_back({col.role, col.pack, col.index, names[col.index].raw, col.scale, col.clock, out});
    rec.columns.push_back({col.role, col.pack, names[col.index].raw, col.scale});
    rec.notes.push_back(col.note);
  };
  use(a.time, &rec.time_s);
  if (a.current) use(*a.current, &rec.current_a);
  if (a.voltage) use(*a.voltage, &rec.voltage_v);
  if (a.power) use(*a.power, &rec.power_w);
  if (a.motor_current) use(*a.motor_current, &rec.motor_current_a);
  rec.pack_voltage_v.resize(a.packs.size());
  for (std::size_t k = 0; k < a.packs.size(); ++k) use(a.packs[k], &rec.pack_voltage_v[k]);
  return used;
}

// How each row's current gets hilstand's sign, noted in `rec`.
RowSign row_sign(const Assignment& a, const std::vector<HeaderName>& names, Format format,
                 const ReadOptions& options, Recording& rec) {
  // The sign of a discharge current: the user's word, else the format's.
  const DischargeSign discharge = options.discharge.value_or(a.discharge);
  rec.discharge = discharge;
  // A Maccor export gives the current without its sign, and the step's mode
  // (C, D, R, ...) in a column of its own: the mode gives the sign, unless the
  // user gave the convention.
  // (A plain index and flag: g++ 12 warns of an optional read in the row loop.)
  const bool use_mode = !options.discharge && a.mode_column.has_value();
  const std::size_t mode_col = a.mode_column.value_or(0);
  // Where the file's current is signed by its format's convention, the rows
  // whose sign the mode column contradicts are counted and said.
  const RowSign sign{discharge == DischargeSign::kNegative ? -1.0 : 1.0, use_mode, mode_col,
                     format != Format::kMaccor};
  if (use_mode) {
    rec.notes.push_back(fmt::format("the current's sign from column '{}': {} (each row's step)", names[mode_col].raw,
                                    format == Format::kMaccor ? "C charge, D discharge"
                                                              : "charge (Chg) or discharge (DChg, discharge)"));
  } else if (a.current || a.motor_current || a.power) {
    rec.notes.push_back(fmt::format("discharge is {} in the file ({}); hilstand counts it positive",
                                    discharge == DischargeSign::kNegative ? "negative" : "positive",
                                    options.discharge ? "as given" : a.discharge_why));
  }
  return sign;
}

// What the rows gave beside their values: the bad rows (the first
// kMaxProblems of them said) and the counts the notes give.
struct RowTally {
  std::vector<std::string> problems;
  std::size_t problem_count = 0;
  std::size_t rows = 0;
  std::size_t sign_disagreements = 0;
};

// The rows from `line` on into `rec`'s columns; with `on_block`, handed on
// `block_rows` at a time.
RowTally read_rows(Lines& lines, std::optional<Line> line, Separator sep, const std::vector<HeaderName>& names,
                   const std::vector<Used>& used, const RowSign& sign, const std::string& path,
                   std::size_t block_rows, const std::function<void(const Recording&)>* on_block, Recording& rec) {
  RowTally tally;
  auto problem = [&](std::int64_t number, std::string what) {
    if (++tally.problem_count <= kMaxProblems) tally.problems.push_back(fmt::format("{}:{}: {}", path, number, what));
  };
  std::vector<std::string_view> fields;
  const std::size_t width = names.size();
  const bool header_ends_empty = !names.empty() && names.back().raw.empty();
  std::vector<double> values(used.size());
  double last_time = -std::numeric_limits<double>::infinity();
  auto hand_on = [&] {
    (*on_block)(rec);
    for (auto& u : used) u.out->clear();
    rec.lines.clear();
  };
  for (; line; line = lines.next()) {
    split_fields(line->text, sep, fields);
    // A trailing separator (an empty last field) is tolerated in a row, and
    // its absence in a row where the header has one (Maccor's trailing tab).
    if (fields.size() == width + 1 && trim_blanks(fields.back()).empty()) fields.pop_back();
    if (fields.size() + 1 == width && header_ends_empty) fields.emplace_back();
    if (fields.size() != width) {
      problem(line->number, fmt::format("{} fields where the header has {}", fields.size(), width));
      continue;
    }
    std::string what;
    if (!row_values(fields, used, sign, values, tally.sign_disagreements, what)) {
      problem(line->number, std::move(what));
      continue;
    }
    if (values[0] < last_time) {
      problem(line->number, fmt::format("time {} s is before the previous row's {} s; rows must be in time order "
                                        "(a row may repeat the previous row's time, not go back)",
                                        values[0], last_time));
      continue;
    }
    if (values[0] == last_time) ++rec.repeated_times;
    last_time = values[0];
    for (std::size_t u = 0; u < used.size(); ++u) used[u].out->push_back(values[u]);
    rec.lines.push_back(line->number);
    ++tally.rows;
    if (on_block != nullptr && rec.size() >= block_rows) hand_on();
  }
  if (on_block != nullptr && rec.size() > 0) hand_on();
  return tally;
}

// The rows of `lines` into a Recording; with `on_block`, handed on
// `block_rows` at a time and the returned Recording left without rows.
Recording read_lines(Lines& lines, const std::string& path, const ReadOptions& options, std::size_t block_rows,
                     const std::function<void(const Recording&)>* on_block) {
  Recording rec;
  rec.path = path;
  std::size_t skipped = 0;
  const auto [header_text, header_number] = find_header(lines, path, options, skipped);
  const Line header_line{header_text, header_number};
  const Line* header = &header_line;
  std::vector<std::string_view> fields;
  std::vector<HeaderName> names;
  std::optional<Line> first_row = lines.next();
  lines.release_head();
  const Separator sep = choose_separator(header->text, first_row ? first_row->text : std::string_view());
  split_fields(header->text, sep, fields);
  names.clear();
  for (auto f : fields) names.push_back(parse_header_name(f));
  std::vector<std::string> raw_names;
  for (const auto& n : names) raw_names.push_back(n.raw);

  const Format format = detect_format(names, skipped > 0);
  rec.format = std::string(format_name(format));
  if (skipped > 0) {
    rec.notes.push_back(fmt::format("header on line {} after {} line{} of preamble; {}-separated", header->number,
                                    skipped, skipped == 1 ? "" : "s", separator_name(sep)));
  }

  // Which column fills each quantity, and its unit.
  const Assignment a = assign_columns(names, format, options.columns, path, header->number);
  const std::vector<Used> used = use_columns(a, names, rec);
  const RowSign sign = row_sign(a, names, format, options, rec);

  // Rows.
  const RowTally tally = read_rows(lines, first_row, sep, names, used, sign, path, block_rows, on_block, rec);
  if (tally.problem_count > 0) {
    std::string message = fmt::format("{} bad row{} (columns: {}):", tally.problem_count,
                                      tally.problem_count == 1 ? "" : "s", names_list(raw_names));
    for (const auto& p : tally.problems) message += "\n  " + p;
    if (tally.problem_count > kMaxProblems) {
      message += fmt::format("\n  ... and {} more", tally.problem_count - kMaxProblems);
    }
    throw InputError(message);
  }
  if (tally.rows == 0) throw InputError(path, header->number, "no data rows after the header");
  if (rec.repeated_times > 0) {
    rec.notes.push_back(fmt::format("{} row{} at the same time as the row before (a step change at the same test "
                                    "time): kept in file order, each an instantaneous change",
                                    rec.repeated_times, rec.repeated_times == 1 ? "" : "s"));
  }
  if (tally.sign_disagreements > 0) {
    rec.notes.push_back(fmt::format("{} row{} where column '{}' contradicts the sign {} gives the current: the step's "
                                    "word taken",
                                    tally.sign_disagreements, tally.sign_disagreements == 1 ? "" : "s",
                                    names[sign.mode_col].raw, a.discharge_why));
  }
  return rec;
}

std::ifstream open_for_reading(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path, 0, "cannot open file for reading");
  return in;
}

}  // namespace

Recording parse_recording(std::string_view text, const std::string& path, const ReadOptions& options) {
  Lines lines(text);
  return read_lines(lines, path, options, 0, nullptr);
}

// A file (or a pipe, e.g. <(zcat run.csv.gz)) is read a block at a time: only
// the rows it holds take memory, never the text.
Recording read_recording(const std::string& path, const ReadOptions& options) {
  std::ifstream in = open_for_reading(path);
  Lines lines(in, path);
  return read_lines(lines, path, options, 0, nullptr);
}

Recording stream_recording(const std::string& path, const ReadOptions& options, std::size_t block_rows,
                           const std::function<void(const Recording& block)>& on_block) {
  std::ifstream in = open_for_reading(path);
  Lines lines(in, path);
  return read_lines(lines, path, options, std::max<std::size_t>(block_rows, 1), &on_block);
}

std::vector<double> current_or_from_power(Recording& r) {
  if (!r.current_a.empty()) return r.current_a;
  if (r.power_w.empty() || r.voltage_v.empty()) {
    throw InputError(r.path, 0, "the file has no current column, nor power and voltage to work it out from");
  }
  std::vector<double> i(r.size());
  for (std::size_t k = 0; k < i.size(); ++k) {
    if (r.voltage_v[k] <= 0) {
      throw InputError(r.path, r.lines[k],
                       fmt::format("voltage {} V: the current cannot be worked out from power / voltage", r.voltage_v[k]));
    }
    i[k] = r.power_w[k] / r.voltage_v[k];
  }
  r.notes.push_back("current = power / voltage (the file gives no current)");
  return i;
}

}  // namespace hilstand::data
