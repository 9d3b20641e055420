#pragma once
// PROVISIONAL (pg-read branch): the API of the lead's drivers/pg/pg_connection.h
// as announced, enough for the read path; replaced by the lead's file on merge.

#include <libpq-fe.h>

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
  const std::string& sqlstate() const { return sqlstate_; }

 private:
  std::string sqlstate_;
};

class Result {
 public:
  explicit Result(PGresult* r) : r_(r, &PQclear) {}
  int rows() const { return PQntuples(r_.get()); }
  int columns() const { return PQnfields(r_.get()); }
  bool is_null(int r, int c) const { return PQgetisnull(r_.get(), r, c) != 0; }
  std::string_view text(int r, int c) const {
    return {PQgetvalue(r_.get(), r, c), static_cast<std::size_t>(PQgetlength(r_.get(), r, c))};
  }
  unsigned type_oid(int c) const { return PQftype(r_.get(), c); }
  std::string column_name(int c) const { return PQfname(r_.get(), c); }
  std::int64_t affected() const;

 private:
  std::unique_ptr<PGresult, void (*)(PGresult*)> r_;
};

class Connection {
 public:
  explicit Connection(std::string url);
  ~Connection();
  Connection(const Connection&) = delete;
  Connection& operator=(const Connection&) = delete;

  Result exec(std::string_view sql, std::string_view operation);
  Result exec_params(std::string_view sql, const std::vector<std::optional<std::string>>& params,
                     std::string_view operation);
  const std::string& url_for_messages() const { return url_for_messages_; }

 private:
  Result check(PGresult* r, std::string_view operation);

  std::string url_for_messages_;
  PGconn* conn_ = nullptr;
};

// The URL without its password, for messages.
std::string url_without_password(std::string_view url);

}  // namespace hilstand::pg
