#pragma once
// The results database a command works on: --db, else the HILSTAND_DB
// environment variable, else results.db. A postgresql:// or postgres:// URL is
// the lab-wide PostgreSQL store (drivers/pg), anything else an SQLite file.

#include <cstdlib>
#include <string>

namespace hilstand::cli {

inline std::string results_db(const std::string& given) {
  if (!given.empty()) return given;
  if (const char* env = std::getenv("HILSTAND_DB"); env && *env) return env;
  return "results.db";
}

}  // namespace hilstand::cli
