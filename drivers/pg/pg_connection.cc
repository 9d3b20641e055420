// PROVISIONAL (pg-read branch): see pg_connection.h.
#include "pg/pg_connection.h"

#include <fmt/format.h>

#include <cstdlib>

namespace hilstand::pg {

PgError::PgError(std::string url, std::string operation, std::string sqlstate, const std::string& detail)
    : StoreError(std::move(url), std::move(operation), 0, detail), sqlstate_(std::move(sqlstate)) {}

std::int64_t Result::affected() const {
  const char* n = PQcmdTuples(r_.get());
  return n && *n ? std::strtoll(n, nullptr, 10) : 0;
}

std::string url_without_password(std::string_view url) {
  const std::size_t scheme = url.find("://");
  if (scheme == std::string_view::npos) return std::string(url);
  const std::size_t at = url.find('@', scheme + 3);
  const std::size_t slash = url.find('/', scheme + 3);
  if (at == std::string_view::npos || (slash != std::string_view::npos && slash < at)) return std::string(url);
  const std::size_t colon = url.find(':', scheme + 3);
  if (colon == std::string_view::npos || colon > at) return std::string(url);
  return fmt::format("{}{}", url.substr(0, colon), url.substr(at));
}

Connection::Connection(std::string url) : url_for_messages_(url_without_password(url)) {
  char* err = nullptr;
  PQconninfoOption* opts = PQconninfoParse(url.c_str(), &err);
  if (!opts) {
    const std::string detail = err ? err : "not a connection URL";
    PQfreemem(err);
    throw PgError(url_for_messages_, "connecting", "", fmt::format("malformed URL: {}", detail));
  }
  PQconninfoFree(opts);
  conn_ = PQconnectdb(url.c_str());
  if (PQstatus(conn_) != CONNECTION_OK) {
    std::string detail = PQerrorMessage(conn_);
    while (!detail.empty() && detail.back() == '\n') detail.pop_back();
    PQfinish(conn_);
    conn_ = nullptr;
    throw PgError(url_for_messages_, "connecting", "08001", detail);
  }
}

Connection::~Connection() { PQfinish(conn_); }

Result Connection::check(PGresult* r, std::string_view operation) {
  const ExecStatusType st = PQresultStatus(r);
  if (st == PGRES_COMMAND_OK || st == PGRES_TUPLES_OK) return Result(r);
  const char* state = r ? PQresultErrorField(r, PG_DIAG_SQLSTATE) : nullptr;
  std::string detail = r ? PQresultErrorMessage(r) : PQerrorMessage(conn_);
  while (!detail.empty() && detail.back() == '\n') detail.pop_back();
  const std::string sqlstate = state ? state : "";
  PQclear(r);
  throw PgError(url_for_messages_, std::string(operation), sqlstate, detail);
}

Result Connection::exec(std::string_view sql, std::string_view operation) {
  return check(PQexec(conn_, std::string(sql).c_str()), operation);
}

Result Connection::exec_params(std::string_view sql, const std::vector<std::optional<std::string>>& params,
                               std::string_view operation) {
  std::vector<const char*> values;
  for (const auto& p : params) values.push_back(p ? p->c_str() : nullptr);
  return check(PQexecParams(conn_, std::string(sql).c_str(), static_cast<int>(values.size()), nullptr,
                            values.data(), nullptr, nullptr, 0),
               operation);
}

}  // namespace hilstand::pg
