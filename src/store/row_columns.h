#pragma once
// Reading a results database's columns, for the ResultsReader's row reads
// (results_reader_rows.cc, results_reader_follow.cc): NULL as kNoValue or
// nothing, and the stored text of an enum checked against what this hilstand
// knows. Internal to src/store.

#include <fmt/format.h>

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>

#include "common/enum_text.h"
#include "common/error.h"
#include "store/results_reader.h"

namespace hilstand::store::row_columns {

template <typename Q>  // Statement or SqlQuery
double col(const Q& s, int i) { return s.is_null(i) ? kNoValue : s.column_double(i); }

template <typename Q>
std::optional<std::int64_t> col_int(const Q& s, int i) {
  if (s.is_null(i)) return std::nullopt;
  return s.column_int(i);
}

template <typename Q>
std::string col_text(const Q& s, int i) { return s.is_null(i) ? std::string() : s.column_text(i); }

// The enum of a stored text column; text no value of E has is an error naming
// where it was found, e.g. "predictions.verdict of row 12 is 'maybe'".
template <typename E, typename Q>
E parse_column(const Q& s, int i, std::optional<E> (*parse)(std::string_view), const std::string& db_path,
               std::string_view table, std::string_view column, std::int64_t rowid, std::string_view known) {
  const std::string text = col_text(s, i);
  if (auto v = parse(text)) return *v;
  throw StoreError(db_path, fmt::format("reading {}", table), 0,
                   fmt::format("{}.{} of row {} is '{}', which this hilstand does not know (it knows {}); the file "
                               "may have been written by a newer hilstand",
                               table, column, rowid, excerpt(text), known));
}

// What each enum column may hold, for the message above: from the enums' own tables.
inline const std::string kOutcomes = texts_of(all_outcomes());
inline const std::string kEndKinds = texts_of(all_end_kinds());
inline const std::string kEventKinds = texts_of(all_event_kinds());
inline const std::string kVerdicts = texts_of(all_verdicts());
inline const std::string kAnalysisKinds = texts_of(all_analysis_kinds());
inline const std::string kInputRoles = texts_of(all_input_roles());
inline const std::string kStepKinds = texts_of(all_step_kinds());

}  // namespace hilstand::store::row_columns
