#include "pg/pg_connection.h"

#include <fmt/format.h>

#include <charconv>
#include <cmath>
#include <stdexcept>
#include <utility>

namespace hilstand::pg {

PgError::PgError(std::string url, std::string operation, std::string sqlstate, const std::string& detail)
    : store::StoreError(std::move(url), std::move(operation), 0,
                        sqlstate.empty() ? detail : fmt::format("{} (SQLSTATE {})", detail, sqlstate)),
      sqlstate_(std::move(sqlstate)) {}

bool is_postgres_url(std::string_view db) { return db.starts_with("postgresql://") || db.starts_with("postgres://"); }

std::string url_without_password(std::string_view url) {
  // scheme://[user[:password]@]host...: drop ":password" from the userinfo.
  const auto scheme = url.find("://");
  if (scheme == std::string_view::npos) return std::string(url);
  const auto start = scheme + 3;
  const auto end_of_authority = url.find_first_of("/?", start);
  const auto authority = url.substr(start, end_of_authority == std::string_view::npos ? url.npos : end_of_authority - start);
  const auto at = authority.rfind('@');
  std::string out(url);
  if (at != std::string_view::npos) {
    const auto colon = authority.substr(0, at).find(':');
    if (colon != std::string_view::npos) out.erase(start + colon, at - colon);
  }
  // A password may also come as a query parameter.
  if (const auto q = out.find("password="); q != std::string::npos && out.find('?') < q) {
    const auto amp = out.find('&', q);
    out.replace(q, (amp == std::string::npos ? out.size() : amp) - q, "password=***");
  }
  return out;
}

Param param(std::int64_t v) { return std::to_string(v); }
Param param(double v) {
  if (std::isnan(v)) return std::nullopt;
  if (std::isinf(v)) return v > 0 ? std::string("Infinity") : std::string("-Infinity");
  return fmt::format("{:.17g}", v);
}
Param param(std::string_view v) { return std::string(v); }
Param param(const std::optional<double>& v) { return v ? param(*v) : std::nullopt; }
Param param(const std::optional<std::int64_t>& v) { return v ? param(*v) : std::nullopt; }

std::string Result::text(int row, int col) const {
  return std::string(PQgetvalue(r_.get(), row, col), static_cast<std::size_t>(PQgetlength(r_.get(), row, col)));
}

std::int64_t Result::int64(int row, int col) const {
  const char* s = PQgetvalue(r_.get(), row, col);
  const char* e = s + PQgetlength(r_.get(), row, col);
  std::int64_t v = 0;
  const auto [p, ec] = std::from_chars(s, e, v);
  if (ec != std::errc() || p != e) {
    throw std::invalid_argument(fmt::format("column {} holds '{}', not an integer", column_name(col), std::string(s, e)));
  }
  return v;
}

double Result::real(int row, int col) const {
  if (is_null(row, col)) return std::nan("");
  return std::strtod(PQgetvalue(r_.get(), row, col), nullptr);
}

std::optional<std::int64_t> Result::optional_int64(int row, int col) const {
  if (is_null(row, col)) return std::nullopt;
  return int64(row, col);
}

std::int64_t Result::affected() const {
  const char* s = PQcmdTuples(r_.get());
  return s && *s ? std::strtoll(s, nullptr, 10) : 0;
}

Connection::Connection(std::string url, ConnectOptions options) : display_url_(url_without_password(url)) {
  const std::string timeout = std::to_string(options.connect_timeout.count());
  const std::string idle = std::to_string(options.keepalive_idle.count());
  // expand_dbname: the URL is expanded first, and the keywords after it set
  // what it does not (libpq, "Database Connection Control Functions").
  const char* keys[] = {"dbname", "connect_timeout", "keepalives", "keepalives_idle", "keepalives_interval",
                        "keepalives_count", "application_name", nullptr};
  const char* values[] = {url.c_str(), timeout.c_str(), "1", idle.c_str(), "2", "3",
                          options.application_name.c_str(), nullptr};
  conn_ = PQconnectdbParams(keys, values, 1);
  if (conn_ == nullptr) throw PgError(display_url_, "connecting", "", "out of memory");
  if (PQstatus(conn_) != CONNECTION_OK) {
    std::string msg = PQerrorMessage(conn_);
    while (!msg.empty() && (msg.back() == '\n' || msg.back() == ' ')) msg.pop_back();
    PQfinish(conn_);
    conn_ = nullptr;
    PgError e(display_url_, "connecting", "", msg + " (check the URL, that the server runs and accepts this user)");
    e.connection_lost_ = true;
    throw e;
  }
  // Messages and numbers in one known form whatever the server's defaults.
  exec("SET client_encoding = 'UTF8'; SET extra_float_digits = 3; SET client_min_messages = warning",
       "setting up the session");
}

Connection::~Connection() {
  if (conn_) PQfinish(conn_);
}

void Connection::fail(std::string_view operation, const PGresult* r) const {
  std::string sqlstate;
  std::string msg;
  if (r) {
    if (const char* s = PQresultErrorField(r, PG_DIAG_SQLSTATE)) sqlstate = s;
    msg = PQresultErrorMessage(r);
  }
  if (msg.empty()) msg = PQerrorMessage(conn_);
  while (!msg.empty() && (msg.back() == '\n' || msg.back() == ' ')) msg.pop_back();
  if (msg.empty()) msg = "no answer from the server";
  PgError e(display_url_, std::string(operation), sqlstate, msg);
  // Class 08 is a connection exception; a result-less failure or a dead
  // connection means the answer never came (the statement may or may not
  // have been carried out: callers that must know make it idempotent).
  e.connection_lost_ = sqlstate.starts_with("08") || sqlstate == "57P01" || sqlstate == "57P02" ||
                       sqlstate == "57P03" || PQstatus(conn_) != CONNECTION_OK || r == nullptr;
  throw e;
}

Result Connection::check(PGresult* r, std::string_view operation) const {
  Result result(r);
  const ExecStatusType s = r ? PQresultStatus(r) : PGRES_FATAL_ERROR;
  if (s == PGRES_COMMAND_OK || s == PGRES_TUPLES_OK || s == PGRES_COPY_IN || s == PGRES_EMPTY_QUERY) return result;
  fail(operation, r);
}

Result Connection::exec(std::string_view sql, std::string_view operation) {
  const std::string s(sql);
  return check(PQexec(conn_, s.c_str()), operation);
}

Result Connection::exec_params(std::string_view sql, const std::vector<Param>& params, std::string_view operation) {
  const std::string s(sql);
  std::vector<const char*> values;
  values.reserve(params.size());
  for (const auto& p : params) values.push_back(p ? p->c_str() : nullptr);
  return check(PQexecParams(conn_, s.c_str(), static_cast<int>(values.size()), nullptr, values.data(), nullptr,
                            nullptr, 0),
               operation);
}

void Connection::copy_in(std::string_view copy_sql, std::string_view data, std::string_view operation) {
  Result start = exec(copy_sql, operation);
  if (PQresultStatus(start.handle()) != PGRES_COPY_IN) {
    throw PgError(display_url_, std::string(operation), "", "the statement did not start a COPY FROM STDIN");
  }
  // Sent in pieces so a large batch never needs a second copy in memory.
  constexpr std::size_t kPiece = 1 << 20;
  for (std::size_t at = 0; at < data.size(); at += kPiece) {
    const std::size_t n = std::min(kPiece, data.size() - at);
    if (PQputCopyData(conn_, data.data() + at, static_cast<int>(n)) != 1) fail(operation);
  }
  if (PQputCopyEnd(conn_, nullptr) != 1) fail(operation);
  Result end(PQgetResult(conn_));
  // Drain: libpq hands over one result per statement, then nullptr.
  while (PGresult* more = PQgetResult(conn_)) PQclear(more);
  if (!end.handle() || PQresultStatus(end.handle()) != PGRES_COMMAND_OK) fail(operation, end.handle());
}

void append_copy_field(std::string& row, const Param& v) {
  if (!v) {
    row += "\\N";
    return;
  }
  for (const char c : *v) {
    switch (c) {
      case '\\': row += "\\\\"; break;
      case '\t': row += "\\t"; break;
      case '\n': row += "\\n"; break;
      case '\r': row += "\\r"; break;
      default: row += c;
    }
  }
}

PgTransaction::PgTransaction(Connection& c, std::string_view operation, std::string_view begin_sql)
    : c_(c), operation_(operation) {
  c_.exec(begin_sql, operation_);
}

PgTransaction::~PgTransaction() {
  if (!done_ && c_.ok()) PQclear(PQexec(c_.handle(), "ROLLBACK"));
}

void PgTransaction::commit() {
  Result r = c_.exec("COMMIT", operation_);
  done_ = true;
  // COMMIT of a transaction an error has aborted answers ROLLBACK, not an error.
  if (std::string_view(PQcmdStatus(r.handle())) != "COMMIT") {
    throw PgError(c_.url_for_messages(), operation_, "", "the transaction was rolled back by the server");
  }
}

}  // namespace hilstand::pg
