#pragma once
// The results schema on PostgreSQL (src/store/SCHEMA.md, "PostgreSQL"). A lab
// store started at SQLite's schema version 7: the same tables, columns and
// views, with the dialect's differences kept few and named in one place
// (pg_schema.cc). Later versions are migrations written
// for both engines. The schema's identity is a row of `hilstand_schema`
// (SQLite keeps it in PRAGMA application_id and user_version).

#include "pg/pg_connection.h"

namespace hilstand::pg {

// The version this build writes; equal to store::kSchemaVersion
// (static_assert in pg_schema.cc).
inline constexpr int kPgSchemaVersion = 10;

struct PgSchemaCheck {
  int found_version = 0;  // 0 for an empty database
  bool created = false;
  bool migrated = false;  // an older version's store brought to this one
};

// Checks that the database is empty or a hilstand store of this version.
// An empty one gets the schema, an older version its migrations, in one
// transaction when `may_write`; a reader
// (may_write false) is told which command creates it. Another program's
// database (tables but no hilstand_schema row) or a newer schema is refused
// with a PgError that says so. Safe when several stands open the same new
// database at once (an advisory lock orders them).
PgSchemaCheck check_and_migrate(Connection& c, bool may_write);

}  // namespace hilstand::pg
