#pragma once
// PROVISIONAL (pg-read branch): the lead's pg_schema.h replaces this on merge.

#include "pg/pg_connection.h"

namespace hilstand::pg {

// Checks that the database holds the hilstand schema (here: only that its tables are there).
void check_and_migrate(Connection& db, bool may_write);

}  // namespace hilstand::pg
