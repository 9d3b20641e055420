#pragma once
// The results database a command works on: --db, else the HILSTAND_DB
// environment variable, else results.db. A postgresql:// or postgres:// URL is
// the lab-wide PostgreSQL store (drivers/pg), anything else an SQLite file;
// this is the one place that decides.

#include <cstdlib>
#include <memory>
#include <string>

#include "pg/pg_query.h"
#include "store/results_reader.h"

namespace hilstand::cli {

inline constexpr const char* kDbHelp =
    "Results database: an SQLite file or postgresql://user@host/dbname (default: $HILSTAND_DB, else results.db)";

inline std::string results_db(const std::string& given) {
  if (!given.empty()) return given;
  if (const char* env = std::getenv("HILSTAND_DB"); env && *env) return env;
  return "results.db";
}

// A reader of the reading commands (runs, show, export, query, report, metrics, reprocess).
inline std::unique_ptr<store::ResultsReader> open_results_reader(const std::string& given) {
  return pg::open_reader(results_db(given));
}

}  // namespace hilstand::cli
