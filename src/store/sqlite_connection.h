#pragma once
// SqlConnection over the SQLite classes of sqlite.h.

#include <memory>
#include <string>
#include <string_view>

#include "store/sql_connection.h"
#include "store/sqlite.h"

namespace hilstand::store {

class SqliteConnection : public SqlConnection {
 public:
  explicit SqliteConnection(std::unique_ptr<Database> db) : db_(std::move(db)) {}

  SqlEngine engine() const override { return SqlEngine::kSqlite; }
  const std::string& name() const override { return db_->path(); }
  std::unique_ptr<SqlQuery> prepare(std::string_view sql, std::string_view operation) override;
  Database* sqlite() override { return db_.get(); }
  bool cancelled(const StoreError& e) const override { return (e.sqlite_code() & 0xff) == SQLITE_INTERRUPT; }

 private:
  std::unique_ptr<Database> db_;
};

}  // namespace hilstand::store
