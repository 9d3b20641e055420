#include "store/sqlite.h"

#include <fmt/format.h>

#include <cmath>
#include <utility>

namespace hilstand::store {

StoreError::StoreError(std::string db_path, std::string operation, int sqlite_code, const std::string& detail)
    : std::runtime_error(fmt::format("results database {}: {} failed: {}", db_path, operation, detail)),
      db_path_(std::move(db_path)),
      operation_(std::move(operation)),
      sqlite_code_(sqlite_code) {}

namespace {

std::string hint_for(int rc) {
  switch (rc & 0xff) {
    case SQLITE_FULL: return " (the disk or the database's size limit is full: free space or choose another --db)";
    case SQLITE_READONLY: return " (the database is read-only here)";
    case SQLITE_BUSY: return " (another process holds the write lock; try again when it is done)";
    case SQLITE_IOERR: return " (an I/O error: check the disk and that the file is on a local file system)";
    case SQLITE_CANTOPEN: return " (check that the file and its directory exist and are accessible)";
    case SQLITE_CORRUPT: return " (the file is damaged: recover it with `sqlite3 FILE .recover`)";
    case SQLITE_NOTADB: return " (the file is not an SQLite database)";
    default: return "";
  }
}

}  // namespace

Database::Database(std::string path, OpenMode mode, std::chrono::milliseconds busy_timeout) : path_(std::move(path)) {
  int flags = SQLITE_OPEN_NOMUTEX;  // one connection per thread
  switch (mode) {
    case OpenMode::kReadWriteCreate: flags |= SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE; break;
    case OpenMode::kReadWrite: flags |= SQLITE_OPEN_READWRITE; break;
    case OpenMode::kReadOnly: flags |= SQLITE_OPEN_READONLY; break;
  }
  const int rc = sqlite3_open_v2(path_.c_str(), &db_, flags, nullptr);
  if (rc != SQLITE_OK) {
    const std::string detail = db_ ? sqlite3_errmsg(db_) : sqlite3_errstr(rc);
    sqlite3_close_v2(db_);
    db_ = nullptr;
    throw StoreError(path_, "open", rc, detail + hint_for(rc));
  }
  sqlite3_extended_result_codes(db_, 1);
  sqlite3_busy_timeout(db_, static_cast<int>(busy_timeout.count()));
}

Database::~Database() {
  // close_v2 defers the close until every statement is finalised, so member
  // order in the owners cannot leak the handle.
  sqlite3_close_v2(db_);
}

void Database::fail(int rc, std::string_view operation) const {
  throw StoreError(path_, std::string(operation), rc, std::string(sqlite3_errmsg(db_)) + hint_for(rc));
}

void Database::exec(std::string_view sql, std::string_view operation) {
  const std::string text(sql);
  char* message = nullptr;
  const int rc = sqlite3_exec(db_, text.c_str(), nullptr, nullptr, &message);
  if (rc != SQLITE_OK) {
    const std::string detail = message ? message : sqlite3_errstr(rc);
    sqlite3_free(message);
    throw StoreError(path_, std::string(operation), rc, detail + hint_for(rc));
  }
}

Value Database::scalar(std::string_view sql, std::string_view operation) {
  Statement s(*this, sql, operation);
  if (!s.step()) return std::monostate{};
  return s.column_value(0);
}

std::int64_t Database::scalar_int(std::string_view sql, std::string_view operation) {
  Statement s(*this, sql, operation);
  if (!s.step()) throw StoreError(path_, std::string(operation), 0, "no row returned");
  return s.column_int(0);
}

Statement::Statement(Database& db, std::string_view sql, std::string_view operation)
    : db_(&db), operation_(operation) {
  const char* tail = nullptr;
  const int rc = sqlite3_prepare_v3(db.handle(), sql.data(), static_cast<int>(sql.size()), SQLITE_PREPARE_PERSISTENT,
                                    &stmt_, &tail);
  if (rc != SQLITE_OK) db.fail(rc, operation_);
  if (!stmt_) throw StoreError(db.path(), operation_, 0, "the SQL text holds no statement");
  // Trailing text other than whitespace or ';' is a second statement that would be silently ignored.
  for (const char* p = tail; p && p < sql.data() + sql.size(); ++p) {
    if (*p != ' ' && *p != '\n' && *p != '\t' && *p != '\r' && *p != ';') {
      sqlite3_finalize(stmt_);
      stmt_ = nullptr;
      throw StoreError(db.path(), operation_, 0, "only one SQL statement at a time");
    }
  }
}

Statement::~Statement() { sqlite3_finalize(stmt_); }

Statement::Statement(Statement&& other) noexcept
    : db_(other.db_), stmt_(std::exchange(other.stmt_, nullptr)), operation_(std::move(other.operation_)) {}

void Statement::check_bind(int rc, int index) {
  if (rc != SQLITE_OK) db_->fail(rc, fmt::format("{} (binding parameter {})", operation_, index));
}

Statement& Statement::bind(int index, std::int64_t v) {
  check_bind(sqlite3_bind_int64(stmt_, index, v), index);
  return *this;
}

Statement& Statement::bind(int index, double v) {
  if (std::isnan(v)) return bind_null(index);
  check_bind(sqlite3_bind_double(stmt_, index, v), index);
  return *this;
}

Statement& Statement::bind(int index, std::string_view v) {
  check_bind(sqlite3_bind_text(stmt_, index, v.data(), static_cast<int>(v.size()), SQLITE_TRANSIENT), index);
  return *this;
}

Statement& Statement::bind_blob(int index, std::string_view bytes) {
  // An empty file is a zero-length BLOB, not NULL (a null pointer would bind NULL).
  if (bytes.empty()) {
    check_bind(sqlite3_bind_zeroblob(stmt_, index, 0), index);
  } else {
    check_bind(sqlite3_bind_blob64(stmt_, index, bytes.data(), bytes.size(), SQLITE_TRANSIENT), index);
  }
  return *this;
}

Statement& Statement::bind(int index, std::optional<double> v) { return v ? bind(index, *v) : bind_null(index); }

Statement& Statement::bind(int index, std::optional<std::int64_t> v) {
  return v ? bind(index, *v) : bind_null(index);
}

Statement& Statement::bind(int index, const Value& v) {
  if (const auto* i = std::get_if<std::int64_t>(&v)) return bind(index, *i);
  if (const auto* d = std::get_if<double>(&v)) return bind(index, *d);
  if (const auto* t = std::get_if<std::string>(&v)) return bind(index, std::string_view(*t));
  return bind_null(index);
}

Statement& Statement::bind_null(int index) {
  check_bind(sqlite3_bind_null(stmt_, index), index);
  return *this;
}

bool Statement::step() {
  const int rc = sqlite3_step(stmt_);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  // Reset so the statement can be reused after the caller handles the error.
  sqlite3_reset(stmt_);
  db_->fail(rc, operation_);
}

void Statement::run() {
  while (step()) {
  }
  reset();
}

void Statement::reset() {
  sqlite3_reset(stmt_);
  sqlite3_clear_bindings(stmt_);
}

int Statement::column_count() const { return sqlite3_column_count(stmt_); }
std::string Statement::column_name(int i) const { return sqlite3_column_name(stmt_, i); }
bool Statement::is_null(int i) const { return sqlite3_column_type(stmt_, i) == SQLITE_NULL; }
std::int64_t Statement::column_int(int i) const { return sqlite3_column_int64(stmt_, i); }
double Statement::column_double(int i) const { return sqlite3_column_double(stmt_, i); }

std::string Statement::column_text(int i) const {
  const auto* p = reinterpret_cast<const char*>(sqlite3_column_text(stmt_, i));
  return p ? std::string(p, static_cast<std::size_t>(sqlite3_column_bytes(stmt_, i))) : std::string();
}

std::string Statement::column_blob(int i) const {
  const auto* p = static_cast<const char*>(sqlite3_column_blob(stmt_, i));
  return p ? std::string(p, static_cast<std::size_t>(sqlite3_column_bytes(stmt_, i))) : std::string();
}

std::optional<double> Statement::column_optional_double(int i) const {
  if (is_null(i)) return std::nullopt;
  return column_double(i);
}

Value Statement::column_value(int i) const {
  switch (sqlite3_column_type(stmt_, i)) {
    case SQLITE_INTEGER: return column_int(i);
    case SQLITE_FLOAT: return column_double(i);
    case SQLITE_NULL: return std::monostate{};
    default: return column_text(i);  // text; blobs shown as their bytes
  }
}

Transaction::Transaction(Database& db, std::string_view operation) : db_(db), operation_(operation) {
  db_.exec("BEGIN IMMEDIATE", operation_ + " (begin)");
}

Transaction::~Transaction() {
  if (!done_ && db_.in_transaction()) sqlite3_exec(db_.handle(), "ROLLBACK", nullptr, nullptr, nullptr);
}

void Transaction::commit() {
  db_.exec("COMMIT", operation_ + " (commit)");
  done_ = true;
}

ReadTransaction::ReadTransaction(Database& db, std::string_view operation) : db_(db) { db_.exec("BEGIN", operation); }

ReadTransaction::~ReadTransaction() { sqlite3_exec(db_.handle(), "COMMIT", nullptr, nullptr, nullptr); }

}  // namespace hilstand::store
