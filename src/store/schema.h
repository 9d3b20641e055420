#pragma once
// The results database's identity and schema versions (see SCHEMA.md). A new
// database is built by running every migration from version 0, so an old
// database and a new one go through the same code.

#include <cstdint>
#include <string>

#include "store/sqlite.h"

namespace hilstand::store {

// PRAGMA application_id: "HILS". Tells a hilstand database from any other SQLite file.
inline constexpr std::int64_t kApplicationId = 0x48494C53;
// PRAGMA user_version: the schema this build writes. See SCHEMA.md for the history.
inline constexpr int kSchemaVersion = 10;

struct SchemaCheck {
  int found_version = 0;   // 0 for an empty file
  bool created = false;    // the file was empty and now holds the schema
  bool migrated = false;   // an older schema was brought up to kSchemaVersion
};

// Checks that `db` is an empty file or a hilstand database of this or an older
// schema. An empty or older one is brought to kSchemaVersion in one transaction
// when `may_write`; otherwise (a read-only connection) that is reported as an
// error saying which command would migrate it. Another program's database or a
// newer schema is refused with a StoreError that says so.
SchemaCheck check_and_migrate(Database& db, bool may_write);

// A SQL expression over a samples row: the highest pack with a voltage in it
// (CASE WHEN pack8_voltage_v IS NOT NULL THEN 8 ... ELSE 2 END; 2 when packs
// 3.. are NULL, the columns every version has had).
std::string highest_pack_sql();

// The SQL of migration `to_version` (1..kSchemaVersion), for tests that build an old database by hand.
const char* migration_sql(int to_version);

}  // namespace hilstand::store
