#include "store/row_writer.h"

#include <fmt/format.h>

#include <cmath>
#include <stdexcept>

#include "store/results_store.h"
#include "store/sha256.h"
#include "store/tables.h"
#include "store/uuid.h"

namespace hilstand::store {
namespace {

// The columns a header gives: all but the id (the database's) and those set
// when the run ends.
bool from_header(const Column& c) { return !c.primary_key && !c.set_at_end; }

// INSERT INTO table (every column a header gives) VALUES (?, ...).
std::string header_insert(const Table& t) {
  std::string columns, params;
  for (const Column& c : t.columns) {
    if (!from_header(c)) continue;
    columns += fmt::format("{}{}", columns.empty() ? "" : ", ", c.name);
    params += params.empty() ? "?" : ", ?";
  }
  return fmt::format("INSERT INTO {} ({}) VALUES ({})", t.name, columns, params);
}

template <typename ValueOf>
void bind_header(Statement& s, const Table& t, const ValueOf& value_of) {
  int p = 1;
  for (const Column& c : t.columns) {
    if (from_header(c)) s.bind(p++, value_of(c.name));
  }
}

template <typename T>
Value optional_value(const std::optional<T>& v) {
  return v ? Value(*v) : Value();
}

// The value of a runs column from the run's header: where a header field
// meets its column. A column described (tables.cc) and not given here stops
// the first write, which every store test makes.
Value run_value(std::string_view column, const RunHeader& h, const std::string& uuid) {
  if (column == "campaign_id") return optional_value(h.campaign_id);
  if (column == "campaign_position") return optional_value(h.campaign_position);
  if (column == "experiment_name") return h.experiment_name;
  if (column == "experiment_path") return h.experiment_path;
  if (column == "experiment_text") return h.experiment_text;
  if (column == "experiment_sha256") return sha256_hex(h.experiment_text);
  if (column == "hilstand_version") return h.hilstand_version;
  if (column == "stand_identity") return h.stand_identity;
  if (column == "started_at_utc") return format_utc(h.started_at);
  if (column == "settings_json") return h.settings_json;
  if (column == "seed") return optional_value(h.seed);
  if (column == "uuid") return uuid;
  if (column == "stand_host") return h.stand_host;
  if (column == "cycler_serial") return h.cycler_serial;
  if (column == "channel") return optional_value(h.channel);
  if (column == "profile_end_s") return optional_value(h.profile_end_s);
  if (column == "prediction_interval_s") return optional_value(h.prediction_interval_s);
  throw std::logic_error(fmt::format("runs.{} is described (store/tables.cc) but a run header gives no value for it "
                                     "(row_writer.cc, run_value)",
                                     column));
}

Value campaign_value(std::string_view column, const CampaignHeader& c, const std::string& uuid) {
  if (column == "name") return c.name;
  if (column == "file_path") return c.file_path;
  if (column == "file_text") return c.file_text;
  if (column == "file_sha256") return sha256_hex(c.file_text);
  if (column == "created_at_utc") return format_utc(c.created_at);
  if (column == "notes") return c.notes;
  if (column == "uuid") return uuid;
  throw std::logic_error(fmt::format("campaigns.{} is described (store/tables.cc) but a campaign header gives no "
                                     "value for it (row_writer.cc, campaign_value)",
                                     column));
}

}  // namespace

RowWriter::RowWriter(Database& db)
    : insert_sample(db, "samples", sample_fields<Statement>(), "inserting a sample"),
      insert_estimate(db, "estimates", estimate_fields<Statement>(), "inserting an estimate"),
      insert_prediction(db, "predictions", prediction_fields<Statement>(), "inserting a prediction"),
      insert_parasitic(db, "parasitic_estimates", parasitic_fields<Statement>(), "inserting a parasitic estimate"),
      insert_event(db, "events", event_fields<Statement>(), "inserting an event"),
      insert_step(db, "steps", step_fields<Statement>(), "inserting a procedure step"),
      insert_campaign(db, header_insert(table("campaigns")), "creating a campaign"),
      insert_run(db, header_insert(table("runs")), "writing the run header"),
      end_run(db,
              "UPDATE runs SET ended_at_utc = ?, outcome = ?, reason = ?, "
              "cycler_serial = CASE WHEN ?5 = '' THEN cycler_serial ELSE ?5 END, end_kind = ?6 "
              "WHERE id = ?4 AND ended_at_utc IS NULL",
              "writing the run's end"),
      insert_analysis(db,
                      "INSERT INTO analyses (run_id, name, kind, created_at_utc, settings_json, hilstand_version, "
                      "notes) VALUES (?, ?, 'reprocess', ?, ?, ?, ?)",
                      "creating an analysis"),
      find_live(db, "SELECT id FROM analyses WHERE run_id = ? AND kind = 'live'", "finding a run's live analysis"),
      insert_input_file(db, "INSERT OR IGNORE INTO input_files (sha256, size_bytes, content) VALUES (?, ?, ?)",
                        "storing a run's input file"),
      insert_run_input(db, "INSERT INTO run_inputs (run_id, role, path, sha256) VALUES (?, ?, ?, ?)",
                       "recording a run's input"),
      db_(db) {}

void RowWriter::write_estimate(std::int64_t run, std::optional<std::int64_t> analysis, const EstimateRow& r) {
  insert_estimate.write({run, analysis}, r);
}
void RowWriter::write_prediction(std::int64_t run, std::optional<std::int64_t> analysis, const PredictionRow& r) {
  insert_prediction.write({run, analysis}, r);
}
void RowWriter::write_parasitic(std::int64_t run, std::optional<std::int64_t> analysis, const ParasiticRow& r) {
  insert_parasitic.write({run, analysis}, r);
}
void RowWriter::write_event(std::int64_t run, std::optional<std::int64_t> analysis, const EventRow& e) {
  insert_event.write({run, analysis}, e);
}
void RowWriter::write_step(std::int64_t run, const StepRow& r) { insert_step.write({run, std::nullopt}, r); }
void RowWriter::write_sample(std::int64_t run, const SampleRow& r) { insert_sample.write({run, std::nullopt}, r); }

std::int64_t RowWriter::write_campaign(const CampaignHeader& c) {
  const std::string uuid = c.uuid.empty() ? new_uuid_v4() : c.uuid;
  bind_header(insert_campaign, table("campaigns"), [&](std::string_view column) { return campaign_value(column, c, uuid); });
  insert_campaign.run();
  return db_.last_insert_rowid();
}

std::int64_t RowWriter::write_run(const RunHeader& h) {
  const std::string uuid = h.uuid.empty() ? new_uuid_v4() : h.uuid;
  bind_header(insert_run, table("runs"), [&](std::string_view column) { return run_value(column, h, uuid); });
  insert_run.run();
  const std::int64_t id = db_.last_insert_rowid();
  for (const InputFile& f : h.inputs) write_run_input(id, to_string(f.role), f.path, f.content);
  return id;
}

void RowWriter::write_run_input(std::int64_t run, std::string_view role, const std::string& path,
                                std::string_view content) {
  const std::string sha = sha256_hex(content);
  insert_input_file.bind(1, sha).bind(2, static_cast<std::int64_t>(content.size())).bind_blob(3, content);
  insert_input_file.run();
  insert_run_input.bind(1, run).bind(2, role).bind(3, path).bind(4, sha);
  insert_run_input.run();
}

void RowWriter::write_end(std::int64_t run, RunOutcome outcome, const std::string& reason,
                          std::chrono::system_clock::time_point ended_at, const std::string& cycler_serial,
                          EndKind kind) {
  Statement& s = end_run;
  s.bind(1, format_utc(ended_at)).bind(2, to_string(outcome)).bind(3, reason).bind(4, run).bind(5, cycler_serial);
  s.bind(6, to_string(kind));
  s.run();
  if (db_.changes() != 1) throw StoreError(db_.path(), fmt::format("ending run {}", run), 0, "no open run with that id");
}

std::optional<std::int64_t> RowWriter::find_live_analysis(std::int64_t run) {
  find_live.bind(1, run);
  std::optional<std::int64_t> id;
  if (find_live.step()) id = find_live.column_int(0);
  find_live.reset();
  return id;
}

}  // namespace hilstand::store
