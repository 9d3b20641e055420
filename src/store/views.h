#pragma once
// The views of a results database, written once for both engines.
//
// A view holds no data: it is derived from the tables. So the views are not
// part of the migrations' history. Every migration, on SQLite
// (store/schema.cc) and on PostgreSQL (drivers/pg/pg_schema.cc), drops the
// views, changes the tables and creates the current views from here. A new
// view, or a changed one, is written here once and comes with a new schema
// version on both engines.

#include <string>

namespace hilstand::store {

enum class SqlDialect { kSqlite, kPostgres };

// DROP VIEW IF EXISTS for every view any schema version has had, those that
// depend on others first.
std::string drop_views_sql(SqlDialect dialect);

// CREATE VIEW for the current schema's views, in `dialect`. The one difference
// is rp_episodes' text: SQLite's printf and group_concat, PostgreSQL's format,
// string_agg and hilstand_g3 (pg_schema.cc), which writes %#.3g as SQLite does.
std::string create_views_sql(SqlDialect dialect);

}  // namespace hilstand::store
