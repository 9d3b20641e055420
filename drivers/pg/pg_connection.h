#pragma once
// A thin RAII layer over libpq, PostgreSQL's C client: a connection that
// cannot be copied, results freed on scope exit, parameters passed as text
// (never spliced into SQL), COPY for bulk rows. Every failure is a PgError, a
// StoreError naming the server (its URL without the password), the operation,
// the server's message and its SQLSTATE, so the callers that already stop a
// run on a StoreError treat both engines alike.

#include <libpq-fe.h>

#include <chrono>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "store/sqlite.h"  // StoreError

namespace hilstand::pg {

class PgError : public store::StoreError {
 public:
  PgError(std::string url, std::string operation, std::string sqlstate, const std::string& detail);
  // The five-character SQLSTATE (e.g. "23505" unique violation, "57014" query
  // cancelled, "08006" connection failure); empty when the error is not the
  // server's (the connection was lost before an answer).
  const std::string& sqlstate() const { return sqlstate_; }
  // The connection itself failed (lost, refused, never made): retry later,
  // unlike an error in the statement.
  bool connection_lost() const { return connection_lost_; }

 private:
  friend class Connection;
  std::string sqlstate_;
  bool connection_lost_ = false;
};

// True for a PostgreSQL connection URI ("postgresql://" or "postgres://"):
// how --db and HILSTAND_DB tell a lab store from an SQLite file.
bool is_postgres_url(std::string_view db);
// The URL with any password removed, for messages and logs.
std::string url_without_password(std::string_view url);

// One parameter, in PostgreSQL's text form; nullopt is NULL.
using Param = std::optional<std::string>;
Param param(std::int64_t v);
Param param(double v);  // NaN is NULL; otherwise round-trip exact ("%.17g")
Param param(std::string_view v);
Param param(const std::optional<double>& v);
Param param(const std::optional<std::int64_t>& v);

// A query's result (libpq's PGresult), freed with this object.
class Result {
 public:
  Result() = default;
  explicit Result(PGresult* r) : r_(r) {}
  int rows() const { return r_ ? PQntuples(r_.get()) : 0; }
  int columns() const { return r_ ? PQnfields(r_.get()) : 0; }
  bool is_null(int row, int col) const { return PQgetisnull(r_.get(), row, col) != 0; }
  std::string text(int row, int col) const;
  std::int64_t int64(int row, int col) const;  // throws std::invalid_argument for non-integers
  double real(int row, int col) const;          // NULL reads NaN
  std::optional<std::int64_t> optional_int64(int row, int col) const;
  std::string column_name(int col) const { return PQfname(r_.get(), col); }
  Oid type_oid(int col) const { return PQftype(r_.get(), col); }
  // Rows changed by INSERT/UPDATE/DELETE (PQcmdTuples).
  std::int64_t affected() const;
  PGresult* handle() const { return r_.get(); }

 private:
  struct Free {
    void operator()(PGresult* r) const { PQclear(r); }
  };
  std::unique_ptr<PGresult, Free> r_;
};

struct ConnectOptions {
  std::chrono::seconds connect_timeout{5};
  // TCP keepalives, so a server that vanished without closing (a cable, a
  // power cut) is noticed in about this long rather than the kernel's hours.
  std::chrono::seconds keepalive_idle{5};
  std::string application_name = "hilstand";
};

class Connection {
 public:
  // Connects to `url` (a libpq connection URI). Throws PgError naming the
  // server without its password.
  explicit Connection(std::string url, ConnectOptions options = {});
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  // The URL without its password: what messages name.
  const std::string& url_for_messages() const { return display_url_; }
  PGconn* handle() const { return conn_; }
  bool ok() const { return PQstatus(conn_) == CONNECTION_OK; }
  bool in_transaction() const { return PQtransactionStatus(conn_) != PQTRANS_IDLE; }

  // One or more statements without parameters (DDL, BEGIN, SET); the last
  // statement's result.
  Result exec(std::string_view sql, std::string_view operation);
  // One statement with $1..$n parameters in text form.
  Result exec_params(std::string_view sql, const std::vector<Param>& params, std::string_view operation);
  // COPY ... FROM STDIN (text format): `data` is the rows, tab-separated,
  // newline-terminated, \N for NULL (copy_field escapes a value).
  void copy_in(std::string_view copy_sql, std::string_view data, std::string_view operation);

  // Throws PgError for this connection's last error.
  [[noreturn]] void fail(std::string_view operation, const PGresult* r = nullptr) const;

 private:
  Result check(PGresult* r, std::string_view operation) const;

  std::string display_url_;
  PGconn* conn_ = nullptr;
};

// Appends `v` to a COPY text-format row: backslash, tab, newline and carriage
// return escaped; nullopt as \N.
void append_copy_field(std::string& row, const Param& v);

// BEGIN on construction, ROLLBACK in the destructor unless commit() succeeded.
class PgTransaction {
 public:
  PgTransaction(Connection& c, std::string_view operation, std::string_view begin_sql = "BEGIN");
  ~PgTransaction();
  PgTransaction(const PgTransaction&) = delete;
  PgTransaction& operator=(const PgTransaction&) = delete;
  void commit();

 private:
  Connection& c_;
  std::string operation_;
  bool done_ = false;
};

}  // namespace hilstand::pg
