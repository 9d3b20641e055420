#include "store/sqlite_connection.h"

namespace hilstand::store {
namespace {

class SqliteQuery : public SqlQuery {
 public:
  SqliteQuery(Database& db, std::string_view sql, std::string_view operation) : s_(db, sql, operation) {}

  bool step() override { return s_.step(); }
  void reset() override { s_.reset(); }
  int column_count() const override { return s_.column_count(); }
  std::string column_name(int i) const override { return s_.column_name(i); }
  bool is_null(int i) const override { return s_.is_null(i); }
  std::int64_t column_int(int i) const override { return s_.column_int(i); }
  double column_double(int i) const override { return s_.column_double(i); }
  std::string column_text(int i) const override { return s_.column_text(i); }
  Value column_value(int i) const override { return s_.column_value(i); }
  std::string column_blob(int i) const override { return s_.column_blob(i); }

 private:
  void bind_int64(int index, std::int64_t v) override { s_.bind(index, v); }
  void bind_double(int index, double v) override { s_.bind(index, v); }
  void bind_text(int index, std::string_view v) override { s_.bind(index, v); }
  void bind_null_value(int index) override { s_.bind_null(index); }

  Statement s_;
};

}  // namespace

std::unique_ptr<SqlQuery> SqliteConnection::prepare(std::string_view sql, std::string_view operation) {
  return std::make_unique<SqliteQuery>(*db_, sql, operation);
}

}  // namespace hilstand::store
