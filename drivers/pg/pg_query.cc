#include "pg/pg_query.h"

#include <fmt/format.h>

#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <optional>
#include <stdexcept>
#include <vector>

#include "pg/pg_schema.h"

namespace hilstand::pg {
namespace {

// Type OIDs (pg_type.dat).
constexpr unsigned kBool = 16, kBytea = 17, kInt8 = 20, kInt2 = 21, kInt4 = 23, kOid = 26, kFloat4 = 700,
                   kFloat8 = 701, kNumeric = 1700;

bool is_integer(unsigned oid) { return oid == kInt8 || oid == kInt2 || oid == kInt4 || oid == kOid; }
bool is_float(unsigned oid) { return oid == kFloat4 || oid == kFloat8 || oid == kNumeric; }

std::string unhex_bytea(std::string_view t) {
  if (t.substr(0, 2) != "\\x") return std::string(t);  // escape format: left as the server wrote it
  std::string out;
  out.reserve((t.size() - 2) / 2);
  auto nibble = [](char c) { return std::isdigit(static_cast<unsigned char>(c)) ? c - '0' : (c | 0x20) - 'a' + 10; };
  for (std::size_t i = 2; i + 1 < t.size(); i += 2) out += static_cast<char>(nibble(t[i]) * 16 + nibble(t[i + 1]));
  return out;
}

double to_double(std::string_view t) {
  if (t == "NaN") return std::nan("");
  if (t == "Infinity") return HUGE_VAL;
  if (t == "-Infinity") return -HUGE_VAL;
  return std::strtod(std::string(t).c_str(), nullptr);
}

// What both kinds of statement share: the columns of row current_row() of
// current(), typed by its OIDs as SQLite types them, and the parameters in
// text form as bind() sets them. described() is a result with the columns.
class PgStatement : public store::SqlQuery {
 public:
  int column_count() const override { return described().columns(); }
  std::string column_name(int i) const override { return described().column_name(i); }
  bool is_null(int i) const override { return current().is_null(current_row(), i); }
  std::int64_t column_int(int i) const override {
    if (is_null(i)) return 0;
    const unsigned oid = current().type_oid(i);
    const std::string t = current().text(current_row(), i);
    if (oid == kBool) return t == "t" ? 1 : 0;
    if (is_float(oid)) return static_cast<std::int64_t>(to_double(t));
    std::int64_t v = 0;
    std::from_chars(t.data(), t.data() + t.size(), v);
    return v;
  }
  double column_double(int i) const override {
    if (is_null(i)) return 0;
    const unsigned oid = current().type_oid(i);
    if (oid == kBool || is_integer(oid)) return static_cast<double>(column_int(i));
    return to_double(current().text(current_row(), i));
  }
  std::string column_text(int i) const override {
    if (is_null(i)) return {};
    const std::string t = current().text(current_row(), i);
    const unsigned oid = current().type_oid(i);
    if (oid == kBytea) return unhex_bytea(t);
    if (oid == kBool) return t == "t" ? "1" : "0";
    return t;
  }
  std::string column_blob(int i) const override { return column_text(i); }
  store::Value column_value(int i) const override {
    if (is_null(i)) return std::monostate{};
    const unsigned oid = current().type_oid(i);
    if (oid == kBool || is_integer(oid)) return column_int(i);
    if (is_float(oid)) return column_double(i);
    return column_text(i);
  }

 protected:
  virtual const Result& described() const = 0;
  virtual const Result& current() const = 0;
  virtual int current_row() const = 0;

  void bind_int64(int index, std::int64_t v) override { set(index, std::to_string(v)); }
  void bind_double(int index, double v) override {
    if (std::isnan(v)) return set(index, std::nullopt);
    if (std::isinf(v)) return set(index, v > 0 ? "Infinity" : "-Infinity");
    set(index, fmt::format("{}", v));  // the shortest text that reads back as v
  }
  void bind_text(int index, std::string_view v) override { set(index, std::string(v)); }
  void bind_null_value(int index) override { set(index, std::nullopt); }

  std::vector<Param> params_;

 private:
  void set(int index, std::optional<std::string> v) {
    if (index < 1) throw std::invalid_argument(fmt::format("parameter {}: parameters are numbered from 1", index));
    if (params_.size() < static_cast<std::size_t>(index)) params_.resize(static_cast<std::size_t>(index));
    params_[static_cast<std::size_t>(index) - 1] = std::move(v);
  }
};

// A statement sent at its first step (or column description) with
// PQexecParams, its whole result held: the readers' statements, each a run's
// rows of one table at most.
class PgQuery : public PgStatement {
 public:
  PgQuery(Connection& db, std::string sql, std::string operation)
      : db_(db), sql_(std::move(sql)), operation_(std::move(operation)) {}

  bool step() override {
    run();
    return ++row_ < result_->rows();
  }
  void reset() override {
    result_.reset();
    params_.clear();
    row_ = -1;
  }

 private:
  const Result& described() const override { return run(); }
  const Result& current() const override { return *result_; }
  int current_row() const override { return row_; }

  const Result& run() const {
    if (!result_) result_.emplace(db_.exec_params(sql_, params_, operation_));
    return *result_;
  }

  Connection& db_;
  std::string sql_;
  std::string operation_;
  mutable std::optional<Result> result_;
  int row_ = -1;
};

// A statement whose rows come one at a time (libpq's single-row mode), so a
// query over millions of rows holds one: `hilstand query`. Nothing else may
// run on the connection until it is done or reset.
class PgStreamingQuery : public PgStatement {
 public:
  PgStreamingQuery(Connection& db, std::string sql, std::string operation)
      : db_(db), sql_(std::move(sql)), operation_(std::move(operation)) {}
  ~PgStreamingQuery() override { abandon(); }

  bool step() override {
    if (pending_) {
      pending_ = false;
    } else {
      fetch();
    }
    return has_row_;
  }
  void reset() override {
    abandon();
    params_.clear();
  }

 private:
  const Result& described() const override { return first(); }
  const Result& current() const override { return current_; }
  int current_row() const override { return 0; }

  // The first result (a row, or the end with the columns), fetched once for the column descriptions.
  const Result& first() const {
    if (!sent_) {
      auto* self = const_cast<PgStreamingQuery*>(this);
      self->fetch();
      self->pending_ = true;
    }
    return current_;
  }
  void send() {
    std::vector<const char*> values;
    for (const auto& p : params_) values.push_back(p ? p->c_str() : nullptr);
    if (!PQsendQueryParams(db_.handle(), sql_.c_str(), static_cast<int>(values.size()), nullptr, values.data(),
                           nullptr, nullptr, 0)) {
      db_.fail(operation_);
    }
    PQsetSingleRowMode(db_.handle());
    sent_ = true;
  }
  void fetch() {
    if (!sent_) send();
    has_row_ = false;
    if (done_) return;
    Result r(PQgetResult(db_.handle()));
    const ExecStatusType st = r.handle() ? PQresultStatus(r.handle()) : PGRES_FATAL_ERROR;
    if (st == PGRES_SINGLE_TUPLE) {
      current_ = std::move(r);
      has_row_ = true;
      return;
    }
    done_ = true;
    drain();
    if (st == PGRES_TUPLES_OK || st == PGRES_COMMAND_OK) {
      if (r.columns() > 0 || current_.handle() == nullptr) current_ = std::move(r);
      return;
    }
    db_.fail(operation_, r.handle());
  }
  void drain() {
    while (PGresult* rest = PQgetResult(db_.handle())) PQclear(rest);
  }
  // A statement left before its end: the server is asked to stop sending, the rest read and dropped.
  void abandon() {
    if (sent_ && !done_) {
      if (PGcancel* c = PQgetCancel(db_.handle())) {
        char err[256];
        PQcancel(c, err, sizeof err);
        PQfreeCancel(c);
      }
      drain();
    }
    sent_ = done_ = has_row_ = pending_ = false;
    current_ = Result();
  }

  Connection& db_;
  std::string sql_;
  std::string operation_;
  Result current_;
  bool sent_ = false, done_ = false, has_row_ = false, pending_ = false;
};

}  // namespace

std::string translate_placeholders(std::string_view sql) {
  std::string out;
  out.reserve(sql.size() + 8);
  int highest = 0;
  std::size_t i = 0;
  auto copy_until = [&](std::string_view end) {  // copies through `end` (or to the end of the text)
    const std::size_t e = sql.find(end, i);
    const std::size_t stop = e == std::string_view::npos ? sql.size() : e + end.size();
    out.append(sql.substr(i, stop - i));
    i = stop;
  };
  while (i < sql.size()) {
    const char c = sql[i];
    if (c == '\'' || c == '"') {
      // A quoted literal or identifier; a doubled quote inside is two quoted pieces back to back.
      out += c;
      ++i;
      copy_until(std::string_view(&c, 1));
    } else if (sql.compare(i, 2, "--") == 0) {
      copy_until("\n");
    } else if (sql.compare(i, 2, "/*") == 0) {
      out += "/*";
      i += 2;
      copy_until("*/");
    } else if (c == '?') {
      ++i;
      int n = 0;
      const std::size_t digits = i;
      while (i < sql.size() && std::isdigit(static_cast<unsigned char>(sql[i]))) n = n * 10 + (sql[i++] - '0');
      if (i == digits) n = highest + 1;
      highest = std::max(highest, n);
      out += fmt::format("${}", n);
    } else {
      out += c;
      ++i;
    }
  }
  return out;
}

PgSqlConnection::PgSqlConnection(std::unique_ptr<Connection> db) : db_(std::move(db)) {}
PgSqlConnection::~PgSqlConnection() = default;

std::unique_ptr<store::SqlQuery> PgSqlConnection::prepare(std::string_view sql, std::string_view operation) {
  return std::make_unique<PgQuery>(*db_, translate_placeholders(sql), std::string(operation));
}

std::unique_ptr<store::SqlQuery> PgSqlConnection::prepare_streaming(std::string_view sql, std::string_view operation) {
  return std::make_unique<PgStreamingQuery>(*db_, translate_placeholders(sql), std::string(operation));
}

bool PgSqlConnection::cancelled(const store::StoreError& e) const {
  const auto* pg = dynamic_cast<const PgError*>(&e);
  return pg && pg->sqlstate() == "57014";  // query_canceled: the statement timeout, or a cancel request
}

std::unique_ptr<PgSqlConnection> open_for_reading(const std::string& url) {
  auto db = std::make_unique<Connection>(url);
  check_and_migrate(*db, false);
  return std::make_unique<PgSqlConnection>(std::move(db));
}

std::unique_ptr<store::ResultsReader> open_reader(const std::string& db) {
  if (is_postgres_url(db)) return std::make_unique<store::ResultsReader>(open_for_reading(db));
  return std::make_unique<store::ResultsReader>(db);
}

}  // namespace hilstand::pg
