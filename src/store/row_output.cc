// A query's rows written out as a person or a program reads them: CSV, JSON,
// or an aligned table for a terminal (results_reader.h declares them).

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <memory>
#include <ostream>
#include <string>
#include <utility>
#include <variant>
#include <vector>

#include <nlohmann/json.hpp>

#include "store/results_reader.h"

namespace hilstand::store {

std::string format_value(const Value& v) {
  if (std::holds_alternative<std::monostate>(v)) return "";
  if (const auto* i = std::get_if<std::int64_t>(&v)) return fmt::format("{}", *i);
  if (const auto* d = std::get_if<double>(&v)) return fmt::format("{}", *d);
  return std::get<std::string>(v);
}

namespace {

void feed(const QueryResult& r, RowSink& sink) {
  sink.columns(r.columns);
  for (const auto& row : r.rows) sink.row(row);
  sink.end();
}

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n\r") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) {
    if (c == '"') q += '"';
    q += c;
  }
  return q + "\"";
}

class CsvSink : public RowSink {
 public:
  explicit CsvSink(std::ostream& out) : out_(out) {}
  void columns(const std::vector<std::string>& names) override {
    for (std::size_t i = 0; i < names.size(); ++i) out_ << (i ? "," : "") << csv_field(names[i]);
    out_ << '\n';
  }
  void row(const std::vector<Value>& values) override {
    for (std::size_t i = 0; i < values.size(); ++i) out_ << (i ? "," : "") << csv_field(format_value(values[i]));
    out_ << '\n';
  }
  void end() override { out_.flush(); }

 private:
  std::ostream& out_;
};

// An array of objects, each written when its row comes, as nlohmann's dump(2)
// of the whole array would write it.
class JsonSink : public RowSink {
 public:
  explicit JsonSink(std::ostream& out) : out_(out) {}
  void columns(const std::vector<std::string>& names) override { names_ = names; }
  void row(const std::vector<Value>& values) override {
    nlohmann::ordered_json obj = nlohmann::ordered_json::object();
    for (std::size_t i = 0; i < values.size(); ++i) {
      const Value& v = values[i];
      if (const auto* n = std::get_if<std::int64_t>(&v)) {
        obj[names_[i]] = *n;
      } else if (const auto* d = std::get_if<double>(&v)) {
        obj[names_[i]] = *d;
      } else if (const auto* s = std::get_if<std::string>(&v)) {
        obj[names_[i]] = *s;
      } else {
        obj[names_[i]] = nullptr;
      }
    }
    out_ << (rows_++ ? ",\n" : "[\n");
    // Strings are escaped in JSON, so every line break is the layout's.
    const std::string text = obj.dump(2);
    std::size_t begin = 0;
    while (begin <= text.size()) {
      const std::size_t end = text.find('\n', begin);
      out_ << "  " << text.substr(begin, end == std::string::npos ? std::string::npos : end - begin);
      if (end == std::string::npos) break;
      out_ << '\n';
      begin = end + 1;
    }
  }
  void end() override {
    out_ << (rows_ ? "\n]\n" : "[]\n");
    out_.flush();
  }

 private:
  std::ostream& out_;
  std::vector<std::string> names_;
  std::size_t rows_ = 0;
};

class TableSink : public RowSink {
 public:
  TableSink(std::ostream& out, std::size_t aligned_rows) : out_(out), aligned_rows_(std::max<std::size_t>(1, aligned_rows)) {}
  void columns(const std::vector<std::string>& names) override {
    names_ = names;
    width_.assign(names.size(), 0);
    for (std::size_t i = 0; i < names.size(); ++i) width_[i] = names[i].size();
  }
  void row(const std::vector<Value>& values) override {
    std::vector<std::string> line;
    for (const auto& v : values) line.push_back(cell(v));
    if (printed_header_) {
      print_line(line, &values);
      return;
    }
    for (std::size_t i = 0; i < line.size(); ++i) width_[i] = std::max(width_[i], line[i].size());
    held_.push_back({std::move(line), values});
    if (held_.size() >= aligned_rows_) release();
  }
  void end() override {
    release();
    if (cut_ > 0) {
      out_ << fmt::format("({} value(s) cut at {} characters, ending \"...\": --format csv or --format json shows them "
                          "whole)\n",
                          cut_, kMaxWidth);
    }
    out_.flush();
  }

 private:
  static constexpr std::size_t kMaxWidth = 60;  // long text (experiment files) would swamp a terminal

  std::string cell(const Value& v) {
    // Ten significant digits: 2.9 s, not 2.9000000000000004 (csv and json keep every digit).
    std::string s = std::holds_alternative<double>(v) ? fmt::format("{:.10g}", std::get<double>(v)) : format_value(v);
    std::replace(s.begin(), s.end(), '\n', ' ');
    if (s.size() > kMaxWidth) {
      s = s.substr(0, kMaxWidth - 3) + "...";
      ++cut_;
    }
    return s;
  }
  void release() {
    if (printed_header_) return;
    print_line(names_, nullptr);
    for (const auto& [line, values] : held_) print_line(line, &values);
    held_.clear();
    printed_header_ = true;
  }
  void print_line(const std::vector<std::string>& line, const std::vector<Value>* values) {
    for (std::size_t i = 0; i < line.size(); ++i) {
      const bool numeric = values && !std::holds_alternative<std::string>((*values)[i]);
      const std::string pad(width_[i] > line[i].size() ? width_[i] - line[i].size() : 0, ' ');
      out_ << (i ? "  " : "") << (numeric ? pad + line[i] : line[i] + (i + 1 < line.size() ? pad : ""));
    }
    out_ << '\n';
  }

  std::ostream& out_;
  std::size_t aligned_rows_;
  std::vector<std::string> names_;
  std::vector<std::size_t> width_;
  std::vector<std::pair<std::vector<std::string>, std::vector<Value>>> held_;
  bool printed_header_ = false;
  std::size_t cut_ = 0;  // cells shortened to kMaxWidth
};

}  // namespace

std::unique_ptr<RowSink> csv_sink(std::ostream& out) { return std::make_unique<CsvSink>(out); }
std::unique_ptr<RowSink> json_sink(std::ostream& out) { return std::make_unique<JsonSink>(out); }
std::unique_ptr<RowSink> table_sink(std::ostream& out, std::size_t aligned_rows) {
  return std::make_unique<TableSink>(out, aligned_rows);
}

void write_csv(const QueryResult& r, std::ostream& out) {
  CsvSink sink(out);
  feed(r, sink);
}

void write_json(const QueryResult& r, std::ostream& out) {
  JsonSink sink(out);
  feed(r, sink);
}

void write_table(const QueryResult& r, std::ostream& out) {
  TableSink sink(out, r.rows.size());
  feed(r, sink);
}

}  // namespace hilstand::store
