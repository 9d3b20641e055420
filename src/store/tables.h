#pragma once
// The tables of a results database, each described once: its columns in
// order, with their type, NOT NULL, default, reference and allowed values.
//
// - The SQLite file is made by its migrations (schema.cc), which stay as the
//   history of the format; a test (tests/store/tables_test.cc) holds them to
//   these descriptions, column by column.
// - The PostgreSQL tables are made from these descriptions
//   (drivers/pg/pg_schema.cc), in the same order.
// - The run header's writer, the journal's reads, merge and the forwarder
//   take their column lists from here, so a new column is written once here
//   and once as a migration.

#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace hilstand::store {

enum class ColumnType { kInteger, kReal, kText, kBlob };

struct Column {
  std::string_view name;
  ColumnType type = ColumnType::kText;
  bool not_null = false;
  std::string_view default_sql = {};  // the SQL literal after DEFAULT; empty: none
  std::string_view references = {};   // "runs(id)"; empty: none
  // The values a CHECK (name IN (...)) allows, from the enum's table of text
  // (records/records.h); null: any.
  std::vector<std::string_view> (*allowed)() = nullptr;
  // The table's single-column primary key: `id` (SQLite's INTEGER PRIMARY KEY,
  // an identity column on PostgreSQL), or a natural key such as a file's sha256.
  bool primary_key = false;
  // Written when the run ends, not with its header (the runs table only).
  bool set_at_end = false;
};

enum class TableKind {
  kRecord,   // campaigns, runs, analyses, steps, input files: copied by key
  kRunRows,  // a run's data rows, copied by rowid (PostgreSQL numbers them: rowid, source_rowid)
  kJournal,  // a stand's journal only: what was forwarded (no PostgreSQL table)
};

struct Table {
  std::string_view name;
  std::span<const Column> columns;
  TableKind kind = TableKind::kRecord;
  std::string_view constraints = {};  // table constraints after the columns: "UNIQUE (run_id, name)"; empty: none

  // The column's index in `columns`; -1 when the table has none of that name.
  int index_of(std::string_view column) const;
  // The names of the columns in order, but those in `except`.
  std::vector<std::string_view> names(std::span<const std::string_view> except = {}) const;
  // As a statement lists them: "time_s, set_current_a, ...", but those in `except`.
  std::string column_list(std::span<const std::string_view> except = {}) const;
};

// Every table, in the order they are created (a table after those it references).
std::span<const Table> tables();
// The table named `name`; std::invalid_argument for any other name.
const Table& table(std::string_view name);

// "CHECK (outcome IN ('running', ...))" for a column with allowed values; empty otherwise.
std::string check_clause(const Column& c);

}  // namespace hilstand::store
