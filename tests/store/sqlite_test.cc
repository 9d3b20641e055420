// The RAII layer: transactions roll back unless committed, statements are
// reused, and errors name the file and the operation.

#include "store/sqlite.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "support/temp_dir.h"

namespace hilstand::store {
namespace {

using ::testing::HasSubstr;

class SqliteTest : public ::testing::Test {
 protected:
  SqliteTest() : db(dir.file("t.db"), OpenMode::kReadWriteCreate) {
    db.exec("CREATE TABLE t (x INTEGER)", "creating t");
  }
  std::int64_t count() { return db.scalar_int("SELECT COUNT(*) FROM t", "counting"); }

  testing::TempDir dir;
  Database db;
};

TEST_F(SqliteTest, TransactionRollsBackUnlessCommitted) {
  {
    Transaction tx(db, "inserting");
    db.exec("INSERT INTO t VALUES (1)", "inserting");
    EXPECT_EQ(count(), 1);  // visible inside the transaction
  }
  EXPECT_EQ(count(), 0);
  EXPECT_FALSE(db.in_transaction());
  {
    Transaction tx(db, "inserting");
    db.exec("INSERT INTO t VALUES (1)", "inserting");
    tx.commit();
  }
  EXPECT_EQ(count(), 1);
}

TEST_F(SqliteTest, ExceptionInsideTransactionLeavesNothing) {
  try {
    Transaction tx(db, "inserting");
    db.exec("INSERT INTO t VALUES (1)", "inserting");
    db.exec("INSERT INTO no_such_table VALUES (1)", "inserting elsewhere");
    tx.commit();
  } catch (const StoreError&) {
  }
  EXPECT_EQ(count(), 0);
}

TEST_F(SqliteTest, PreparedStatementIsReused) {
  Statement insert(db, "INSERT INTO t VALUES (?)", "inserting");
  for (int i = 0; i < 5; ++i) insert.bind(1, i).run();
  EXPECT_EQ(count(), 5);
  EXPECT_EQ(db.scalar_int("SELECT SUM(x) FROM t", "summing"), 10);
}

TEST_F(SqliteTest, ErrorsNameFileAndOperation) {
  try {
    db.exec("SELECT * FROM missing_table", "reading the missing table");
    FAIL() << "no error";
  } catch (const StoreError& e) {
    EXPECT_THAT(e.what(), HasSubstr(dir.file("t.db")));
    EXPECT_THAT(e.what(), HasSubstr("reading the missing table"));
    EXPECT_THAT(e.what(), HasSubstr("no such table"));
  }
}

TEST_F(SqliteTest, RefusesASecondStatementInOneText) {
  EXPECT_THROW(Statement(db, "SELECT 1; DELETE FROM t", "query"), StoreError);
}

TEST_F(SqliteTest, NanIsStoredAsNull) {
  Statement insert(db, "INSERT INTO t VALUES (?)", "inserting");
  insert.bind(1, std::numeric_limits<double>::quiet_NaN()).run();
  EXPECT_EQ(db.scalar_int("SELECT COUNT(*) FROM t WHERE x IS NULL", "counting"), 1);
}

TEST(Sqlite, OpeningAMissingFileReadOnlyFails) {
  testing::TempDir dir;
  EXPECT_THROW(Database(dir.file("absent.db"), OpenMode::kReadOnly), StoreError);
}

}  // namespace
}  // namespace hilstand::store
