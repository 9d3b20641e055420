// The libpq layer and the PostgreSQL schema against a real throwaway server.

#include "pg/pg_connection.h"

#include <gtest/gtest.h>

#include <cmath>
#include <memory>

#include "pg/pg_schema.h"
#include "support/pg_server.h"

namespace hilstand::pg {
namespace {

using testing::TestPostgres;

// One server for the suite: starting one takes about a second.
class PgTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { server_ = std::make_unique<TestPostgres>(); }
  static void TearDownTestSuite() { server_.reset(); }
  static std::string fresh_database() {
    static int n = 0;
    const std::string name = "conn_" + std::to_string(++n);
    server_->create_database(name);
    return server_->url(name);
  }
  static std::unique_ptr<TestPostgres> server_;
};
std::unique_ptr<TestPostgres> PgTest::server_;

TEST(PgUrl, TellsALabStoreFromAFileAndHidesThePassword) {
  EXPECT_TRUE(is_postgres_url("postgresql://lab@db/results"));
  EXPECT_TRUE(is_postgres_url("postgres://lab@db/results"));
  EXPECT_FALSE(is_postgres_url("results.db"));
  EXPECT_FALSE(is_postgres_url("/data/postgresql/results.db"));
  EXPECT_EQ(url_without_password("postgresql://lab:s3cret@db:5432/results"), "postgresql://lab@db:5432/results");
  EXPECT_EQ(url_without_password("postgresql://lab@db/results?password=s3cret&sslmode=require"),
            "postgresql://lab@db/results?password=***&sslmode=require");
  EXPECT_EQ(url_without_password("postgresql://db/results"), "postgresql://db/results");
}

TEST_F(PgTest, ParametersRoundTripExactlyAndNullsStayNull) {
  Connection c(fresh_database());
  Result r = c.exec_params("SELECT $1::double precision, $2::bigint, $3::text, $4::double precision, $5::text",
                           {param(0.1 + 0.2), param(std::int64_t{-9007199254740993}), param("tab\there 'quoted'"),
                            param(std::nan("")), std::nullopt},
                           "round trip");
  ASSERT_EQ(r.rows(), 1);
  EXPECT_EQ(r.real(0, 0), 0.1 + 0.2);  // exact, not to 15 digits
  EXPECT_EQ(r.int64(0, 1), -9007199254740993);
  EXPECT_EQ(r.text(0, 2), "tab\there 'quoted'");
  EXPECT_TRUE(r.is_null(0, 3));
  EXPECT_TRUE(r.is_null(0, 4));
}

TEST_F(PgTest, CopyCarriesEveryByteAndNull) {
  Connection c(fresh_database());
  c.exec("CREATE TABLE t (a TEXT, b DOUBLE PRECISION)", "creating");
  std::string data;
  for (const auto& [a, b] : std::vector<std::pair<Param, Param>>{
           {param("back\\slash\ttab\nnewline\rcr"), param(1.5)}, {std::nullopt, std::nullopt}, {param(""), param(-0.0)}}) {
    append_copy_field(data, a);
    data += '\t';
    append_copy_field(data, b);
    data += '\n';
  }
  c.copy_in("COPY t (a, b) FROM STDIN", data, "copying");
  Result r = c.exec("SELECT a, b FROM t ORDER BY ctid", "reading");
  ASSERT_EQ(r.rows(), 3);
  EXPECT_EQ(r.text(0, 0), "back\\slash\ttab\nnewline\rcr");
  EXPECT_EQ(r.real(0, 1), 1.5);
  EXPECT_TRUE(r.is_null(1, 0));
  EXPECT_TRUE(r.is_null(1, 1));
  EXPECT_EQ(r.text(2, 0), "");
}

TEST_F(PgTest, AFailedStatementNamesTheServerTheOperationAndTheSqlState) {
  Connection c(fresh_database());
  try {
    c.exec("SELECT * FROM no_such_table", "reading runs");
    FAIL() << "no error";
  } catch (const PgError& e) {
    EXPECT_EQ(e.sqlstate(), "42P01");
    EXPECT_FALSE(e.connection_lost());
    EXPECT_NE(std::string(e.what()).find("reading runs"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("127.0.0.1"), std::string::npos) << e.what();
  }
}

TEST_F(PgTest, ACommitTheServerRolledBackIsAnError) {
  Connection c(fresh_database());
  c.exec("CREATE TABLE t (a INTEGER PRIMARY KEY)", "creating");
  PgTransaction tx(c, "inserting");
  c.exec("INSERT INTO t VALUES (1)", "inserting");
  // An error inside the transaction aborts it; swallowing it must not let the
  // commit report success.
  EXPECT_THROW(c.exec("INSERT INTO t VALUES (1)", "inserting again"), PgError);
  EXPECT_THROW(tx.commit(), PgError);
  EXPECT_EQ(c.exec("SELECT COUNT(*) FROM t", "counting").int64(0, 0), 0);
}

TEST(PgConnect, AnUnreachableServerIsAClearErrorWithoutThePassword) {
  // A port nobody listens on: the server fixture's own choice, then stopped.
  int port = 0;
  {
    TestPostgres s;
    port = s.port();
  }
  try {
    Connection c(fmt::format("postgresql://lab:s3cret@127.0.0.1:{}/results", port), {.connect_timeout = std::chrono::seconds(2)});
    FAIL() << "connected";
  } catch (const PgError& e) {
    const std::string what = e.what();
    EXPECT_TRUE(e.connection_lost());
    EXPECT_EQ(what.find("s3cret"), std::string::npos) << what;
    EXPECT_NE(what.find(fmt::format("postgresql://lab@127.0.0.1:{}/results", port)), std::string::npos) << what;
  }
}

TEST_F(PgTest, TheSchemaIsCreatedOnceAndRecognisedAfter) {
  const std::string url = fresh_database();
  {
    Connection c(url);
    EXPECT_THROW(check_and_migrate(c, false), PgError);  // a reader never creates it
    const PgSchemaCheck first = check_and_migrate(c, true);
    EXPECT_TRUE(first.created);
    EXPECT_EQ(first.found_version, 0);
  }
  Connection c(url);
  const PgSchemaCheck again = check_and_migrate(c, false);
  EXPECT_FALSE(again.created);
  EXPECT_EQ(again.found_version, kPgSchemaVersion);
  // A run gets its live analysis from the trigger, with the run's record as its settings.
  c.exec("INSERT INTO runs (experiment_name, experiment_path, experiment_text, experiment_sha256, hilstand_version, "
         "stand_identity, started_at_utc, settings_json, uuid) VALUES ('e', 'e.toml', '', '', 'v', 's', "
         "'2026-12-22T00:00:00.000Z', '{\"prognoser\": {\"sigma\": 2}, \"safety\": {\"pack_min_voltage_v\": 17}}', 'u1')",
         "inserting a run");
  Result a = c.exec("SELECT name, kind, settings_json::jsonb -> 'prognoser' ->> 'sigma', "
                    "settings_json::jsonb -> 'safety' ->> 'pack_min_voltage_v' FROM analyses",
                    "reading analyses");
  ASSERT_EQ(a.rows(), 1);
  EXPECT_EQ(a.text(0, 0), "live");
  EXPECT_EQ(a.text(0, 2), "2");
  EXPECT_EQ(a.text(0, 3), "17");
}

TEST_F(PgTest, AnotherProgramsDatabaseIsRefused) {
  const std::string url = fresh_database();
  Connection c(url);
  c.exec("CREATE TABLE invoices (id INTEGER)", "creating");
  try {
    check_and_migrate(c, true);
    FAIL() << "accepted";
  } catch (const PgError& e) {
    EXPECT_NE(std::string(e.what()).find("not a hilstand results database"), std::string::npos) << e.what();
  }
  EXPECT_EQ(c.exec("SELECT COUNT(*) FROM pg_tables WHERE schemaname = 'public'", "counting").int64(0, 0), 1);
}

TEST_F(PgTest, ThePrintfOfTheEpisodeSummaryMatchesSqlites) {
  Connection c(fresh_database());
  check_and_migrate(c, true);
  // %#.3g as SQLite's printf writes it.
  const std::vector<std::pair<double, std::string>> cases = {
      {5.034, "5.03"}, {10.0, "10.0"}, {1.0, "1.00"}, {0.9996, "1.00"}, {9.996, "10.0"}, {123.4, "123."},
      {0.0123, "0.0123"}, {4.2e-5, "4.20e-05"}, {1234.0, "1.23e+03"}};
  for (const auto& [x, want] : cases) {
    EXPECT_EQ(c.exec_params("SELECT hilstand_g3($1)", {param(x)}, "formatting").text(0, 0), want) << x;
  }
}

}  // namespace
}  // namespace hilstand::pg
