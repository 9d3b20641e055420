#pragma once
// Fills a PostgreSQL results database with every row of an SQLite one, rowids
// and ids kept: the same runs as `hilstand run` wrote, for tests that read
// both engines. (The lead's forwarder does this for a live run.)

#include <fmt/format.h>

#include <optional>
#include <string>
#include <vector>

#include "pg/pg_connection.h"
#include "store/sqlite.h"

namespace hilstand::test {

inline std::optional<std::string> as_param(const store::Value& v) {
  if (std::holds_alternative<std::monostate>(v)) return std::nullopt;
  if (const auto* i = std::get_if<std::int64_t>(&v)) return std::to_string(*i);
  if (const auto* d = std::get_if<double>(&v)) return fmt::format("{}", *d);
  return std::get<std::string>(v);
}

inline void copy_sqlite_to_postgres(const std::string& sqlite_path, pg::Connection& pg) {
  store::Database src(sqlite_path, store::OpenMode::kReadOnly);
  pg.exec("BEGIN", "copying");
  // Triggers off: the runs trigger would make each run's live analysis again (it is copied with its id).
  pg.exec("SET LOCAL session_replication_role = replica", "copying");
  struct Table {
    const char* name;
    bool rowid;  // an explicit rowid column in PostgreSQL
  };
  for (const Table t : {Table{"campaigns", false}, Table{"runs", false}, Table{"analyses", false},
                        Table{"samples", true}, Table{"events", true}, Table{"estimates", true},
                        Table{"predictions", true}, Table{"parasitic_estimates", true}, Table{"steps", false}}) {
    std::vector<std::string> columns;
    {
      store::Statement c(src, "SELECT name FROM pragma_table_info(?)", "reading columns");
      c.bind(1, t.name);
      while (c.step()) columns.push_back(c.column_text(0));
    }
    if (columns.empty()) continue;
    if (t.rowid) columns.insert(columns.begin(), "rowid");
    store::Statement rows(src, fmt::format("SELECT {} FROM {} ORDER BY rowid", fmt::join(columns, ", "), t.name),
                          "reading rows");
    const std::string head = fmt::format("INSERT INTO {} ({}) VALUES ", t.name, fmt::join(columns, ", "));
    std::vector<std::optional<std::string>> params;
    std::string values;
    auto flush = [&] {
      if (params.empty()) return;
      pg.exec_params(head + values, params, fmt::format("copying {}", t.name));
      params.clear();
      values.clear();
    };
    int in_batch = 0;
    while (rows.step()) {
      values += values.empty() ? "(" : ",(";
      for (std::size_t i = 0; i < columns.size(); ++i) {
        params.push_back(as_param(rows.column_value(static_cast<int>(i))));
        values += fmt::format("{}${}", i ? "," : "", params.size());
      }
      values += ')';
      if (++in_batch == 500) {
        flush();
        in_batch = 0;
      }
    }
    flush();
    // The identity goes on after the copied ids, as SQLite's rowids would.
    const std::string key = t.rowid ? "rowid" : "id";
    if (t.rowid || std::string(t.name) != "steps") {
      pg.exec(fmt::format("SELECT setval(pg_get_serial_sequence('{0}', '{1}'), COALESCE(MAX({1}), 0) + 1, false) "
                          "FROM {0}",
                          t.name, key),
              "moving the identity");
    }
  }
  pg.exec("COMMIT", "copying");
}

}  // namespace hilstand::test
