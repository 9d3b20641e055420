#pragma once
// A thin RAII layer over the SQLite C API: a database handle that cannot be
// copied, prepared statements that are prepared once and reset for reuse, and
// a transaction that rolls back unless committed. Every failure is a StoreError
// naming the database file, the operation and SQLite's own message.

#include <sqlite3.h>

#include <chrono>
#include <cstdint>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

namespace hilstand::store {

// A write or read of the results database failed. Ends a run: the runner
// catches it, makes the stand safe and reports the store failure.
class StoreError : public std::runtime_error {
 public:
  StoreError(std::string db_path, std::string operation, int sqlite_code, const std::string& detail);

  const std::string& db_path() const { return db_path_; }
  const std::string& operation() const { return operation_; }
  int sqlite_code() const { return sqlite_code_; }  // extended result code, 0 when not from SQLite

 private:
  std::string db_path_;
  std::string operation_;
  int sqlite_code_ = 0;
};

// One value of a result column, as SQLite stores it.
using Value = std::variant<std::monostate, std::int64_t, double, std::string>;

enum class OpenMode {
  kReadWriteCreate,  // the writer: creates the file when missing
  kReadWrite,        // an existing file, for migrations
  kReadOnly,         // SQLITE_OPEN_READONLY: queries only
};

class Statement;

class Database {
 public:
  Database(std::string path, OpenMode mode, std::chrono::milliseconds busy_timeout = std::chrono::seconds(5));
  ~Database();
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;

  const std::string& path() const { return path_; }
  sqlite3* handle() const { return db_; }

  // Runs one or more statements that return no rows (DDL, pragmas, BEGIN).
  void exec(std::string_view sql, std::string_view operation);
  // The first column of the first row of `sql`, e.g. a PRAGMA value.
  Value scalar(std::string_view sql, std::string_view operation);
  std::int64_t scalar_int(std::string_view sql, std::string_view operation);

  std::int64_t last_insert_rowid() const { return sqlite3_last_insert_rowid(db_); }
  int changes() const { return sqlite3_changes(db_); }
  bool in_transaction() const { return sqlite3_get_autocommit(db_) == 0; }

  // Throws StoreError for `rc` (not SQLITE_OK/ROW/DONE), with SQLite's message.
  [[noreturn]] void fail(int rc, std::string_view operation) const;

 private:
  std::string path_;
  sqlite3* db_ = nullptr;
};

// A prepared statement, reused with reset(). Parameters are 1-based.
class Statement {
 public:
  Statement(Database& db, std::string_view sql, std::string_view operation);
  ~Statement();
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  Statement(Statement&& other) noexcept;
  Statement& operator=(Statement&&) = delete;

  Statement& bind(int index, std::int64_t v);
  Statement& bind(int index, int v) { return bind(index, static_cast<std::int64_t>(v)); }
  Statement& bind(int index, double v);           // NaN is stored as NULL
  Statement& bind(int index, std::string_view v);
  Statement& bind(int index, const char* v) { return bind(index, std::string_view(v)); }
  Statement& bind(int index, const std::string& v) { return bind(index, std::string_view(v)); }
  Statement& bind(int index, std::optional<double> v);
  Statement& bind(int index, std::optional<std::int64_t> v);
  Statement& bind(int index, const Value& v);  // as it is: NULL, integer, real or text
  Statement& bind_null(int index);
  Statement& bind_blob(int index, std::string_view bytes);

  // Steps once: true when a row is ready, false when done.
  bool step();
  // Steps to completion of a statement that returns no rows, then resets it
  // (its bindings cleared: every parameter is NULL until bound again).
  void run();
  void reset();  // ready for new bindings (clears the old ones)

  int column_count() const;
  std::string column_name(int i) const;
  bool is_null(int i) const;
  std::int64_t column_int(int i) const;
  double column_double(int i) const;
  std::string column_text(int i) const;
  std::string column_blob(int i) const;  // the bytes of a BLOB (or TEXT) column
  std::optional<double> column_optional_double(int i) const;
  Value column_value(int i) const;
  bool read_only() const { return sqlite3_stmt_readonly(stmt_) != 0; }

 private:
  void check_bind(int rc, int index);

  Database* db_;
  sqlite3_stmt* stmt_ = nullptr;
  std::string operation_;
};

// BEGIN IMMEDIATE on construction (takes the write lock now, so a busy
// database fails here rather than half-way); ROLLBACK in the destructor unless
// commit() succeeded.
class Transaction {
 public:
  Transaction(Database& db, std::string_view operation);
  ~Transaction();
  Transaction(const Transaction&) = delete;
  Transaction& operator=(const Transaction&) = delete;

  void commit();

 private:
  Database& db_;
  std::string operation_;
  bool done_ = false;
};

// BEGIN (deferred) on construction: every read on the connection until the
// destructor sees one snapshot of the file, taken at the first of them. The
// destructor ends it (COMMIT: nothing was written, so an error there loses
// nothing and is ignored). While it is held the writer's checkpoints cannot
// pass the snapshot: hold one for a batch of reads, not longer.
class ReadTransaction {
 public:
  ReadTransaction(Database& db, std::string_view operation);
  ~ReadTransaction();
  ReadTransaction(const ReadTransaction&) = delete;
  ReadTransaction& operator=(const ReadTransaction&) = delete;

 private:
  Database& db_;
};

}  // namespace hilstand::store
