#include "store/schema.h"

#include <fmt/format.h>

#include <string>

#include "common/packs.h"
#include "common/version.h"
#include "store/views.h"

namespace hilstand::store {
namespace {

// Version 1: campaigns, runs, and the per-sample tables.
constexpr const char* kMigration1 = R"sql(
CREATE TABLE campaigns (
  id              INTEGER PRIMARY KEY,
  name            TEXT NOT NULL,
  file_path       TEXT NOT NULL DEFAULT '',
  file_text       TEXT NOT NULL DEFAULT '',
  file_sha256     TEXT NOT NULL DEFAULT '',
  created_at_utc  TEXT NOT NULL,
  notes           TEXT NOT NULL DEFAULT ''
);
CREATE TABLE runs (
  id                 INTEGER PRIMARY KEY,
  campaign_id        INTEGER REFERENCES campaigns(id),
  campaign_position  INTEGER,
  experiment_name    TEXT NOT NULL,
  experiment_path    TEXT NOT NULL,
  experiment_text    TEXT NOT NULL,
  experiment_sha256  TEXT NOT NULL,
  hilstand_version   TEXT NOT NULL,
  stand_identity     TEXT NOT NULL,
  started_at_utc     TEXT NOT NULL,
  ended_at_utc       TEXT,
  outcome            TEXT NOT NULL DEFAULT 'running'
                     CHECK (outcome IN ('running', 'completed', 'aborted', 'failed', 'interrupted')),
  reason             TEXT NOT NULL DEFAULT ''
);
CREATE INDEX runs_by_campaign ON runs (campaign_id, campaign_position);
CREATE INDEX runs_open ON runs (outcome) WHERE ended_at_utc IS NULL;

CREATE TABLE samples (
  run_id                    INTEGER NOT NULL REFERENCES runs(id),
  time_s                    REAL NOT NULL,
  set_current_a             REAL,
  cycler_current_a          REAL,
  battery_current_a         REAL,
  string_voltage_v          REAL,
  pack1_voltage_v           REAL,
  pack2_voltage_v           REAL,
  relay_closed              INTEGER NOT NULL DEFAULT 0,
  parasitic_resistance_ohm  REAL
);
CREATE INDEX samples_by_run ON samples (run_id, time_s);

CREATE TABLE events (
  run_id  INTEGER NOT NULL REFERENCES runs(id),
  time_s  REAL NOT NULL,
  kind    TEXT NOT NULL,
  detail  TEXT NOT NULL DEFAULT ''
);
CREATE INDEX events_by_run ON events (run_id, time_s);
CREATE INDEX events_by_kind ON events (kind, run_id);

CREATE TABLE estimates (
  run_id         INTEGER NOT NULL REFERENCES runs(id),
  time_s         REAL NOT NULL,
  pack           INTEGER NOT NULL,
  soc            REAL,
  soc_std        REAL,
  voltage_est_v  REAL,
  innovation_v   REAL,
  nis            REAL
);
CREATE INDEX estimates_by_run ON estimates (run_id, time_s, pack);

CREATE TABLE predictions (
  run_id                INTEGER NOT NULL REFERENCES runs(id),
  time_s                REAL NOT NULL,
  pack                  INTEGER,
  soc_eom_min           REAL,
  soc_eom_median        REAL,
  soc_eom_max           REAL,
  eod_time_min_s        REAL,
  eod_time_median_s     REAL,
  eod_time_max_s        REAL,
  verdict               TEXT NOT NULL,
  probability_complete  REAL
);
CREATE INDEX predictions_by_run ON predictions (run_id, time_s);
CREATE INDEX predictions_by_verdict ON predictions (run_id, verdict, time_s);
)sql";

// Version 2: the parasitic-load estimates, each run's settings and seed; the
// views run_summary, campaign_summary and event_log (store/views.cc).
constexpr const char* kMigration2 = R"sql(
ALTER TABLE runs ADD COLUMN settings_json TEXT NOT NULL DEFAULT '{}';
ALTER TABLE runs ADD COLUMN seed INTEGER;

CREATE TABLE parasitic_estimates (
  run_id          INTEGER NOT NULL REFERENCES runs(id),
  time_s          REAL NOT NULL,
  i_p_a           REAL,
  R_p_ohm         REAL,
  R_p_median_ohm  REAL
);
CREATE INDEX parasitic_by_run ON parasitic_estimates (run_id, time_s);
)sql";

// Version 3: analyses. A run's estimates, predictions, parasitic estimates and
// detection events are the output of one analysis of its samples: the live one
// (made by the runner, one per run, created by a trigger with the run row so
// the runner's writes are unchanged), or a re-analysis (hilstand reprocess)
// with other prognoser settings. Rows are keyed by analysis_id; run_id stays
// so old queries still read (they now see every analysis of the run: filter
// on analysis_id, or use the live_* views).
constexpr const char* kMigration3 = R"sql(
CREATE TABLE analyses (
  id                INTEGER PRIMARY KEY,
  run_id            INTEGER NOT NULL REFERENCES runs(id),
  name              TEXT NOT NULL,
  kind              TEXT NOT NULL CHECK (kind IN ('live', 'reprocess')),
  created_at_utc    TEXT NOT NULL,
  settings_json     TEXT NOT NULL DEFAULT '{}',
  hilstand_version  TEXT NOT NULL,
  notes             TEXT NOT NULL DEFAULT '',
  UNIQUE (run_id, name)
);
CREATE UNIQUE INDEX analyses_live ON analyses (run_id) WHERE kind = 'live';

-- The live analysis's settings: the prognoser's part of the run's settings.
INSERT INTO analyses (run_id, name, kind, created_at_utc, settings_json, hilstand_version)
SELECT id, 'live', 'live', started_at_utc,
       CASE WHEN json_valid(settings_json) THEN json_object(
         'source', 'the run''s own settings (runs.settings_json)',
         'prognoser', json_extract(settings_json, '$.prognoser'),
         'battery', json_extract(settings_json, '$.battery'),
         'flight_plan_path', json_extract(settings_json, '$.flight_plan_path'),
         'pack_min_voltage_v', json_extract(settings_json, '$.safety.pack_min_voltage_v'),
         'seed', json_extract(settings_json, '$.seed')) ELSE '{}' END,
       hilstand_version
FROM runs;

CREATE TRIGGER runs_live_analysis AFTER INSERT ON runs BEGIN
  INSERT INTO analyses (run_id, name, kind, created_at_utc, settings_json, hilstand_version)
  VALUES (NEW.id, 'live', 'live', NEW.started_at_utc,
          CASE WHEN json_valid(NEW.settings_json) THEN json_object(
            'source', 'the run''s own settings (runs.settings_json)',
            'prognoser', json_extract(NEW.settings_json, '$.prognoser'),
            'battery', json_extract(NEW.settings_json, '$.battery'),
            'flight_plan_path', json_extract(NEW.settings_json, '$.flight_plan_path'),
            'pack_min_voltage_v', json_extract(NEW.settings_json, '$.safety.pack_min_voltage_v'),
            'seed', json_extract(NEW.settings_json, '$.seed')) ELSE '{}' END,
          NEW.hilstand_version);
END;

ALTER TABLE estimates ADD COLUMN analysis_id INTEGER REFERENCES analyses(id);
ALTER TABLE predictions ADD COLUMN analysis_id INTEGER REFERENCES analyses(id);
ALTER TABLE parasitic_estimates ADD COLUMN analysis_id INTEGER REFERENCES analyses(id);
-- NULL for what happened on the stand (relay switches, cut-off, ...); set for
-- what an analysis concluded (detections).
ALTER TABLE events ADD COLUMN analysis_id INTEGER REFERENCES analyses(id);

UPDATE estimates SET analysis_id =
  (SELECT a.id FROM analyses a WHERE a.run_id = estimates.run_id AND a.kind = 'live');
UPDATE predictions SET analysis_id =
  (SELECT a.id FROM analyses a WHERE a.run_id = predictions.run_id AND a.kind = 'live');
UPDATE parasitic_estimates SET analysis_id =
  (SELECT a.id FROM analyses a WHERE a.run_id = parasitic_estimates.run_id AND a.kind = 'live');
UPDATE events SET analysis_id =
  (SELECT a.id FROM analyses a WHERE a.run_id = events.run_id AND a.kind = 'live')
WHERE kind = 'detection';

DROP INDEX estimates_by_run;
DROP INDEX predictions_by_run;
DROP INDEX predictions_by_verdict;
DROP INDEX parasitic_by_run;
CREATE INDEX estimates_by_analysis ON estimates (analysis_id, time_s, pack);
CREATE INDEX predictions_by_analysis ON predictions (analysis_id, time_s);
CREATE INDEX predictions_by_verdict ON predictions (analysis_id, verdict, time_s);
CREATE INDEX parasitic_by_analysis ON parasitic_estimates (analysis_id, time_s);
CREATE INDEX events_by_analysis ON events (analysis_id) WHERE analysis_id IS NOT NULL;

)sql";

// Version 4: the outcome 'unsafe_stop' (a stop that could not make the stand
// safe) and the episodes of a parasitic load (one analysis may see a load come
// and go). SQLite cannot change a CHECK constraint in place, so runs is
// rebuilt by the documented procedure (sqlite.org/lang_altertable.html,
// "other kinds of table schema changes"): foreign keys are off (check_and_migrate
// turns them off around the migration), the views are dropped before any
// migration (check_and_migrate) so the rename does not trip on them, the rows
// are copied with their ids, and the indexes and the trigger are recreated.
constexpr const char* kMigration4 = R"sql(
CREATE TABLE runs_v4 (
  id                 INTEGER PRIMARY KEY,
  campaign_id        INTEGER REFERENCES campaigns(id),
  campaign_position  INTEGER,
  experiment_name    TEXT NOT NULL,
  experiment_path    TEXT NOT NULL,
  experiment_text    TEXT NOT NULL,
  experiment_sha256  TEXT NOT NULL,
  hilstand_version   TEXT NOT NULL,
  stand_identity     TEXT NOT NULL,
  started_at_utc     TEXT NOT NULL,
  ended_at_utc       TEXT,
  outcome            TEXT NOT NULL DEFAULT 'running'
                     CHECK (outcome IN ('running', 'completed', 'aborted', 'failed', 'interrupted', 'unsafe_stop')),
  reason             TEXT NOT NULL DEFAULT '',
  settings_json      TEXT NOT NULL DEFAULT '{}',
  seed               INTEGER
);
INSERT INTO runs_v4 (id, campaign_id, campaign_position, experiment_name, experiment_path, experiment_text,
                     experiment_sha256, hilstand_version, stand_identity, started_at_utc, ended_at_utc, outcome,
                     reason, settings_json, seed)
SELECT id, campaign_id, campaign_position, experiment_name, experiment_path, experiment_text,
       experiment_sha256, hilstand_version, stand_identity, started_at_utc, ended_at_utc, outcome,
       reason, settings_json, seed
FROM runs;
DROP TABLE runs;
ALTER TABLE runs_v4 RENAME TO runs;
CREATE INDEX runs_by_campaign ON runs (campaign_id, campaign_position);
CREATE INDEX runs_open ON runs (outcome) WHERE ended_at_utc IS NULL;
CREATE TRIGGER runs_live_analysis AFTER INSERT ON runs BEGIN
  INSERT INTO analyses (run_id, name, kind, created_at_utc, settings_json, hilstand_version)
  VALUES (NEW.id, 'live', 'live', NEW.started_at_utc,
          CASE WHEN json_valid(NEW.settings_json) THEN json_object(
            'source', 'the run''s own settings (runs.settings_json)',
            'prognoser', json_extract(NEW.settings_json, '$.prognoser'),
            'battery', json_extract(NEW.settings_json, '$.battery'),
            'flight_plan_path', json_extract(NEW.settings_json, '$.flight_plan_path'),
            'pack_min_voltage_v', json_extract(NEW.settings_json, '$.safety.pack_min_voltage_v'),
            'seed', json_extract(NEW.settings_json, '$.seed')) ELSE '{}' END,
          NEW.hilstand_version);
END;

-- 1-based episode of a parasitic load within its analysis; NULL: unknown.
ALTER TABLE parasitic_estimates ADD COLUMN episode INTEGER;
CREATE INDEX parasitic_by_episode ON parasitic_estimates (analysis_id, episode, time_s)
  WHERE episode IS NOT NULL;
)sql";

// Version 5: up to kMaxPacksPerString packs per string. The further packs are
// columns beside pack1/pack2 (ADD COLUMN rewrites nothing: old rows read NULL),
// so queries written against pack1_voltage_v and pack2_voltage_v keep working
// and a sample stays one row; the view sample_pack_voltages gives one row per
// pack for queries over any number of packs.
constexpr const char* kMigration5 = R"sql(
ALTER TABLE samples ADD COLUMN pack3_voltage_v REAL;
ALTER TABLE samples ADD COLUMN pack4_voltage_v REAL;
ALTER TABLE samples ADD COLUMN pack5_voltage_v REAL;
ALTER TABLE samples ADD COLUMN pack6_voltage_v REAL;
ALTER TABLE samples ADD COLUMN pack7_voltage_v REAL;
ALTER TABLE samples ADD COLUMN pack8_voltage_v REAL;
)sql";

// Version 6: procedure runs record their steps, one row each as it ended.
constexpr const char* kMigration6 = R"sql(
CREATE TABLE steps (
  run_id      INTEGER NOT NULL REFERENCES runs(id),
  step_index  INTEGER NOT NULL,
  name        TEXT NOT NULL,
  kind        TEXT NOT NULL,
  started_s   REAL NOT NULL,
  ended_s     REAL NOT NULL,
  end_reason  TEXT NOT NULL,
  charge_c    REAL,
  PRIMARY KEY (run_id, step_index)
);
)sql";

// Version 7: every file a run read, stored once by content, so a run is
// reported and re-analysed from the database alone; a UUID per run and
// campaign (what `hilstand merge` keys on); where a run ran. The UUIDs of
// existing rows are random version-4 ones made here; new ones come from C++.
#define HILSTAND_UUID_V4_SQL                                                                     \
  "lower(hex(randomblob(4))) || '-' || lower(hex(randomblob(2))) || '-4' || "                  \
  "substr(lower(hex(randomblob(2))), 2) || '-' || substr('89ab', 1 + (abs(random()) % 4), 1) || " \
  "substr(lower(hex(randomblob(2))), 2) || '-' || lower(hex(randomblob(6)))"
constexpr const char* kMigration7 =
    "CREATE TABLE input_files (\n"
    "  sha256      TEXT PRIMARY KEY,\n"
    "  size_bytes  INTEGER NOT NULL,\n"
    "  content     BLOB NOT NULL\n"
    ");\n"
    "CREATE TABLE run_inputs (\n"
    "  run_id  INTEGER NOT NULL REFERENCES runs(id),\n"
    "  role    TEXT NOT NULL,\n"
    "  path    TEXT NOT NULL,\n"
    "  sha256  TEXT NOT NULL REFERENCES input_files(sha256),\n"
    "  PRIMARY KEY (run_id, role, path)\n"
    ");\n"
    "ALTER TABLE runs ADD COLUMN uuid TEXT;\n"
    "UPDATE runs SET uuid = " HILSTAND_UUID_V4_SQL ";\n"
    "CREATE UNIQUE INDEX runs_by_uuid ON runs (uuid);\n"
    "ALTER TABLE runs ADD COLUMN stand_host TEXT NOT NULL DEFAULT '';\n"
    "ALTER TABLE runs ADD COLUMN cycler_serial TEXT NOT NULL DEFAULT '';\n"
    "ALTER TABLE runs ADD COLUMN channel INTEGER;\n"
    "ALTER TABLE campaigns ADD COLUMN uuid TEXT;\n"
    "UPDATE campaigns SET uuid = " HILSTAND_UUID_V4_SQL ";\n"
    "CREATE UNIQUE INDEX campaigns_by_uuid ON campaigns (uuid);\n"
    // A stand's journal of runs for the lab store: how far each run has been
    // forwarded (drivers/pg/forwarder.h), written by the forwarder.
    "CREATE TABLE forwarding (\n"
    "  run_id          INTEGER PRIMARY KEY REFERENCES runs(id),\n"
    "  target          TEXT NOT NULL,\n"
    "  end_forwarded   INTEGER NOT NULL DEFAULT 0,\n"
    "  updated_at_utc  TEXT NOT NULL\n"
    ");\n";
#undef HILSTAND_UUID_V4_SQL

// What queries filter a run on, as columns instead of keys of its record
// (records/run_record.h): the replayed profile's end (0 with none) and the
// live prognoser's prediction interval. The runs before read them from their
// records, once, here. And why a run ended as a kind (records.h, EndKind):
// '' for the runs before, whose reason is prose only.
constexpr const char* kMigration8 = R"sql(
ALTER TABLE runs ADD COLUMN profile_end_s REAL;
ALTER TABLE runs ADD COLUMN prediction_interval_s REAL;
ALTER TABLE runs ADD COLUMN end_kind TEXT NOT NULL DEFAULT '' CHECK (end_kind IN ('', 'planned_end', 'cutoff', 'operator_stop', 'implausible_reading', 'cross_check', 'cycler_ended', 'cycler_refused', 'late_tick', 'clock_fault', 'device_error', 'store_error', 'stand_unavailable', 'interrupted', 'error'));
UPDATE runs SET
  profile_end_s = CASE WHEN json_valid(settings_json) THEN json_extract(settings_json, '$.profile_end_s') END,
  prediction_interval_s =
    CASE WHEN json_valid(settings_json) THEN json_extract(settings_json, '$.prognoser.prediction_interval_s') END;
-- A run's live analysis used the run's own settings: its record, whole, instead
-- of keys picked out of it here (the record's keys are known in one place,
-- records/run_record.cc).
DROP TRIGGER runs_live_analysis;
CREATE TRIGGER runs_live_analysis AFTER INSERT ON runs BEGIN
  INSERT INTO analyses (run_id, name, kind, created_at_utc, settings_json, hilstand_version)
  VALUES (NEW.id, 'live', 'live', NEW.started_at_utc, NEW.settings_json, NEW.hilstand_version);
END;
)sql";

// Version 9: a run's name is experiment_name in run_summary and event_log, as
// in runs (they said `name`). Only the views changed, and those every
// migration makes anew.
constexpr const char* kMigration9 = "-- the views only\n";

// Version 10: run_summary says whose run it is: its uuid, stand_host,
// stand_identity (the stand and its address), cycler_serial and channel, as
// runs has them. The views only.
constexpr const char* kMigration10 = "-- the views only\n";

constexpr const char* kMigrations[] = {kMigration1, kMigration2, kMigration3, kMigration4, kMigration5, kMigration6,
                                       kMigration7, kMigration8, kMigration9, kMigration10};
static_assert(std::size(kMigrations) == kSchemaVersion, "one migration per schema version");
static_assert(kMaxPacksPerString == 8, "migration 5 makes the columns pack1_voltage_v .. pack8_voltage_v");

}  // namespace

std::string highest_pack_sql() {
  std::string sql = "CASE";
  for (std::size_t k = kMaxPacksPerString; k > 2; --k) {
    sql += fmt::format(" WHEN pack{0}_voltage_v IS NOT NULL THEN {0}", k);
  }
  return sql + " ELSE 2 END";
}

const char* migration_sql(int to_version) {
  if (to_version < 1 || to_version > kSchemaVersion) return nullptr;
  return kMigrations[to_version - 1];
}

SchemaCheck check_and_migrate(Database& db, bool may_write) {
  auto read_identity = [&](std::int64_t& app, int& version, std::int64_t& objects) {
    app = db.scalar_int("PRAGMA application_id", "reading the application id");
    version = static_cast<int>(db.scalar_int("PRAGMA user_version", "reading the schema version"));
    objects = db.scalar_int("SELECT COUNT(*) FROM sqlite_schema", "reading the schema");
  };
  auto verify = [&](std::int64_t app, int version, std::int64_t objects) {
    const bool empty = app == 0 && version == 0 && objects == 0;
    if (!empty && app != kApplicationId) {
      throw StoreError(db.path(), "opening", 0,
                       fmt::format("not a hilstand results database (application_id {:#x}, hilstand's is {:#x}); "
                                   "choose another file with --db",
                                   app, kApplicationId));
    }
    if (version > kSchemaVersion) {
      throw StoreError(db.path(), "opening", 0,
                       fmt::format("written by a newer hilstand (schema version {}; hilstand {} knows up to version {}); "
                                   "use that newer hilstand or choose another file with --db",
                                   version, kVersion, kSchemaVersion));
    }
    return empty;
  };

  std::int64_t app = 0, objects = 0;
  int version = 0;
  read_identity(app, version, objects);
  const bool empty = verify(app, version, objects);
  SchemaCheck check;
  check.found_version = version;
  if (version == kSchemaVersion) return check;
  if (!may_write) {
    throw StoreError(db.path(), "opening", 0,
                     fmt::format("schema version {} is older than this hilstand's {} and this connection may not write; "
                                 "open it with a writing connection once to migrate it",
                                 version, kSchemaVersion));
  }
  // The table rebuilds of the migrations need foreign keys off (PRAGMA
  // foreign_keys is a no-op inside a transaction, so before it); they are
  // checked with foreign_key_check before the commit and restored after.
  const bool foreign_keys = db.scalar_int("PRAGMA foreign_keys", "reading foreign_keys") != 0;
  if (foreign_keys) db.exec("PRAGMA foreign_keys = OFF", "turning foreign keys off for the migration");
  struct RestoreForeignKeys {
    Database& db;
    bool on;
    ~RestoreForeignKeys() {
      if (on) sqlite3_exec(db.handle(), "PRAGMA foreign_keys = ON", nullptr, nullptr, nullptr);
    }
  } restore{db, foreign_keys};
  Transaction tx(db, "migrating the schema");
  // Another process may have migrated between the check and the write lock.
  read_identity(app, version, objects);
  verify(app, version, objects);
  // The views are derived from the tables, not history: dropped first, made
  // as this version has them last (store/views.h).
  db.exec(drop_views_sql(SqlDialect::kSqlite), "dropping the views for the migration");
  for (int v = version + 1; v <= kSchemaVersion; ++v) {
    db.exec(migration_sql(v), fmt::format("migrating the schema to version {}", v));
  }
  db.exec(create_views_sql(SqlDialect::kSqlite), fmt::format("creating the views of version {}", kSchemaVersion));
  if (foreign_keys) {
    Statement fk(db, "PRAGMA foreign_key_check", "checking foreign keys after the migration");
    if (fk.step()) {
      throw StoreError(db.path(), "migrating the schema", 0,
                       fmt::format("a row of table {} refers to a missing row of {} (nothing was changed; "
                                   "recover the file with `sqlite3 FILE .recover`)",
                                   fk.column_text(0), fk.column_text(2)));
    }
  }
  db.exec(fmt::format("PRAGMA application_id = {}; PRAGMA user_version = {};", kApplicationId, kSchemaVersion),
          "setting the schema version");
  tx.commit();
  check.created = empty;
  check.migrated = !empty;
  return check;
}

}  // namespace hilstand::store
