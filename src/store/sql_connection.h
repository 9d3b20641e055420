#pragma once
// The engine-neutral query interface the reading side is written against: a
// connection that prepares statements, a statement that binds parameters,
// steps rows and reads columns. SQLite (sqlite_connection.h) and PostgreSQL
// (drivers/pg/pg_query.h) implement it; the SQL given is SQLite's dialect with
// `?` / `?N` placeholders, kept to what both engines read the same way (see
// SCHEMA.md, "PostgreSQL"). Errors are StoreError naming the database (a
// file, or a URL without its password) and the operation.

#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "store/sqlite.h"  // StoreError, Value

namespace hilstand::store {

enum class SqlEngine { kSqlite, kPostgres };

// One prepared statement. Parameters are 1-based, columns 0-based; a column
// is read only while step() has a row ready.
class SqlQuery {
 public:
  virtual ~SqlQuery() = default;
  SqlQuery(const SqlQuery&) = delete;
  SqlQuery& operator=(const SqlQuery&) = delete;

  SqlQuery& bind(int index, std::int64_t v) { return bind_int64(index, v), *this; }
  SqlQuery& bind(int index, int v) { return bind(index, static_cast<std::int64_t>(v)); }
  SqlQuery& bind(int index, double v) { return bind_double(index, v), *this; }  // NaN is NULL
  SqlQuery& bind(int index, std::string_view v) { return bind_text(index, v), *this; }
  SqlQuery& bind(int index, const char* v) { return bind(index, std::string_view(v)); }
  SqlQuery& bind(int index, const std::string& v) { return bind(index, std::string_view(v)); }
  SqlQuery& bind(int index, std::optional<double> v) { return v ? bind(index, *v) : bind_null(index); }
  SqlQuery& bind(int index, std::optional<std::int64_t> v) { return v ? bind(index, *v) : bind_null(index); }
  SqlQuery& bind_null(int index) { return bind_null_value(index), *this; }

  // Steps once: true when a row is ready, false when done.
  virtual bool step() = 0;
  // Ready to run again with new bindings (the old ones cleared).
  virtual void reset() = 0;

  virtual int column_count() const = 0;
  virtual std::string column_name(int i) const = 0;
  virtual bool is_null(int i) const = 0;
  virtual std::int64_t column_int(int i) const = 0;
  virtual double column_double(int i) const = 0;
  virtual std::string column_text(int i) const = 0;
  virtual Value column_value(int i) const = 0;
  virtual std::string column_blob(int i) const = 0;  // the bytes of a BLOB (bytea) or text column
  std::optional<double> column_optional_double(int i) const {
    if (is_null(i)) return std::nullopt;
    return column_double(i);
  }

 protected:
  SqlQuery() = default;

 private:
  virtual void bind_int64(int index, std::int64_t v) = 0;
  virtual void bind_double(int index, double v) = 0;
  virtual void bind_text(int index, std::string_view v) = 0;
  virtual void bind_null_value(int index) = 0;
};

// A read connection to a results database of either engine.
class SqlConnection {
 public:
  virtual ~SqlConnection() = default;
  SqlConnection(const SqlConnection&) = delete;
  SqlConnection& operator=(const SqlConnection&) = delete;

  virtual SqlEngine engine() const = 0;
  // The database as messages name it: the file's path, or the URL without its password.
  virtual const std::string& name() const = 0;
  // One statement (StoreError for a second one or a syntax error). On
  // PostgreSQL nothing reaches the server before the first step().
  virtual std::unique_ptr<SqlQuery> prepare(std::string_view sql, std::string_view operation) = 0;
  // The same, for a statement whose rows are handed on as they come and may be
  // many (`hilstand query`): no other statement may run on the connection
  // until it is done or reset. SQLite steps every statement so.
  virtual std::unique_ptr<SqlQuery> prepare_streaming(std::string_view sql, std::string_view operation) {
    return prepare(sql, operation);
  }
  // The SQLite database under this connection, for the SQLite-only reads (the
  // live view's follow reads, the authorizer and progress handler of `query`);
  // nullptr on PostgreSQL.
  virtual Database* sqlite() { return nullptr; }
  // Whether `e`, thrown by a statement of this connection, says the statement
  // was cancelled (interrupted, or its statement timeout passed).
  virtual bool cancelled(const StoreError& e) const = 0;

 protected:
  SqlConnection() = default;
};

}  // namespace hilstand::store
