#pragma once
// Where each row type's fields meet the columns of its table, as the table is
// described (store/tables.h): one entry per field, by column name. A writer
// looks the entries up in its table's column order when it is made, so its
// INSERT follows the description, and a column the description has but no
// entry gives (or an entry for a column it lacks) stops the writer at once
// with a message naming both. Internal to the store (row_writer.h).

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "records/records.h"
#include "store/sqlite.h"

namespace hilstand::store {

// What a row does not hold itself: the run it belongs to, and the analysis.
struct RowKeys {
  std::int64_t run = 0;
  std::optional<std::int64_t> analysis;
};

// Binds the field to parameter `index` of an INSERT of its table.
template <typename Row>
struct Field {
  std::string_view column;
  void (*bind)(Statement&, int index, const RowKeys&, const Row&);
};

std::span<const Field<SampleRow>> sample_fields();
std::span<const Field<EstimateRow>> estimate_fields();
std::span<const Field<PredictionRow>> prediction_fields();
std::span<const Field<ParasiticRow>> parasitic_fields();
std::span<const Field<EventRow>> event_fields();
std::span<const Field<StepRow>> step_fields();

// The entries of `fields` in the described column order of `table`; throws
// std::logic_error for a described column with no entry, or an entry for a
// column the table lacks.
template <typename Row>
std::vector<const Field<Row>*> in_table_order(std::string_view table, std::span<const Field<Row>> fields);

// "a, b, c" of those entries' columns.
template <typename Row>
std::string column_list(const std::vector<const Field<Row>*>& ordered) {
  std::string out;
  for (const Field<Row>* f : ordered) {
    if (!out.empty()) out += ", ";
    out += f->column;
  }
  return out;
}

}  // namespace hilstand::store
