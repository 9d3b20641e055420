#pragma once
// The read path on PostgreSQL: store::SqlConnection over a pg::Connection, so
// ResultsReader (src/store) reads a PostgreSQL results database with the same
// SQL as an SQLite one. A statement is sent with PQexecParams at its first
// step (parameters as text, their types inferred by the server), its result
// held whole; prepare_streaming's rows come one at a time (single-row mode,
// for `hilstand query`). Values
// are typed by the result's type OIDs as SQLite types them (see SCHEMA.md,
// "PostgreSQL").

#include <memory>
#include <string>
#include <string_view>

#include "pg/pg_connection.h"
#include "store/results_reader.h"
#include "store/sql_connection.h"

namespace hilstand::pg {

// SQLite's placeholders as PostgreSQL's: `?` is the next number after the
// highest so far, `?N` is `$N`. String literals, quoted identifiers and
// comments are copied as they are.
std::string translate_placeholders(std::string_view sql);

class PgSqlConnection : public store::SqlConnection {
 public:
  explicit PgSqlConnection(std::unique_ptr<Connection> db);
  ~PgSqlConnection() override;

  store::SqlEngine engine() const override { return store::SqlEngine::kPostgres; }
  const std::string& name() const override { return db_->url_for_messages(); }
  std::unique_ptr<store::SqlQuery> prepare(std::string_view sql, std::string_view operation) override;
  std::unique_ptr<store::SqlQuery> prepare_streaming(std::string_view sql, std::string_view operation) override;
  bool cancelled(const store::StoreError& e) const override;

  Connection& connection() { return *db_; }

 private:
  std::unique_ptr<Connection> db_;
};

// Connects to `url` (postgresql://user@host/dbname) and checks that it holds
// the hilstand schema; a reader never migrates it. Throws StoreError naming
// the URL without its password: a malformed URL, an unreachable server, a
// database that is not a hilstand one.
std::unique_ptr<PgSqlConnection> open_for_reading(const std::string& url);

// A ResultsReader on `db`: PostgreSQL for a postgresql:// or postgres:// URL,
// else the SQLite file. The one place the command line decides the engine.
std::unique_ptr<store::ResultsReader> open_reader(const std::string& db);

}  // namespace hilstand::pg
