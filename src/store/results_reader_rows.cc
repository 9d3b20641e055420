// ResultsReader's typed reads of one run's rows: the SQL the report and
// reprocess need, and the parsing of the stored text (outcome, event kind,
// verdict) into the program's enums, done once, here.

#include <fmt/format.h>

#include "common/error.h"
#include "store/results_reader.h"
#include "store/row_columns.h"
#include "store/schema.h"

namespace hilstand::store {
namespace {

using namespace row_columns;

}  // namespace

RunsRow ResultsReader::run(std::int64_t run_id) {
  if (std::optional<RunsRow> r = find_run(run_id)) return std::move(*r);
  throw InputError(path(), 0,
                   fmt::format("there is no run {} in this database; `hilstand runs --db {}` lists the runs", run_id,
                               path()));
}

std::optional<RunsRow> ResultsReader::find_run(std::int64_t run_id) {
  auto s = conn_->prepare("SELECT r.id, r.campaign_id, r.campaign_position, r.experiment_name, r.experiment_path, "
              "r.experiment_text, r.experiment_sha256, r.hilstand_version, r.stand_identity, r.started_at_utc, "
              "r.ended_at_utc, r.outcome, r.reason, r.settings_json, r.seed, c.name, r.uuid, r.stand_host, "
              "r.cycler_serial, r.channel, r.end_kind "
              "FROM runs r LEFT JOIN campaigns c ON c.id = r.campaign_id WHERE r.id = ?",
              "reading the run");
  s->bind(1, run_id);
  if (!s->step()) return std::nullopt;
  RunsRow r;
  r.id = s->column_int(0);
  r.campaign_id = col_int(*s, 1);
  r.campaign_position = col_int(*s, 2);
  r.experiment_name = col_text(*s, 3);
  r.experiment_path = col_text(*s, 4);
  r.experiment_text = col_text(*s, 5);
  r.experiment_sha256 = col_text(*s, 6);
  r.hilstand_version = col_text(*s, 7);
  r.stand_identity = col_text(*s, 8);
  r.started_at_utc = col_text(*s, 9);
  if (!s->is_null(10)) r.ended_at_utc = s->column_text(10);
  r.outcome = parse_column(*s, 11, &parse_outcome, path(), "runs", "outcome", r.id, kOutcomes);
  r.reason = col_text(*s, 12);
  r.settings_json = col_text(*s, 13);
  r.seed = col_int(*s, 14);
  r.campaign_name = col_text(*s, 15);
  r.uuid = col_text(*s, 16);
  r.stand_host = col_text(*s, 17);
  r.cycler_serial = col_text(*s, 18);
  r.channel = col_int(*s, 19);
  r.end_kind = parse_column(*s, 20, &parse_end_kind, path(), "runs", "end_kind", r.id, kEndKinds);
  return r;
}

std::vector<StoredInput> ResultsReader::run_inputs(std::int64_t run_id) {
  // run_inputs has no rowid column on PostgreSQL: its key (run, role, path) names a row there.
  auto s = conn_->prepare(std::string("SELECT ") + (db_ ? "i.rowid" : "0") + ", i.role, i.path, i.sha256, f.content FROM run_inputs i "
              "JOIN input_files f ON f.sha256 = i.sha256 WHERE i.run_id = ? ORDER BY i.role, i.path",
              "reading the run's input files");
  s->bind(1, run_id);
  std::vector<StoredInput> out;
  while (s->step()) {
    StoredInput in;
    in.file.role = parse_column(*s, 1, &parse_input_role, path(), "run_inputs", "role", s->column_int(0), kInputRoles);
    in.file.path = col_text(*s, 2);
    in.sha256 = col_text(*s, 3);
    in.file.content = s->column_blob(4);
    out.push_back(std::move(in));
  }
  return out;
}

CampaignRecord ResultsReader::campaign(std::int64_t campaign_id) {
  if (std::optional<CampaignRecord> c = find_campaign(campaign_id)) return std::move(*c);
  throw InputError(path(), 0,
                   fmt::format("there is no campaign {} in this database; "
                               "`hilstand query \"SELECT id, name FROM campaigns\" --db {}` lists them",
                               campaign_id, path()));
}

std::optional<CampaignRecord> ResultsReader::find_campaign(std::int64_t campaign_id) {
  auto c = conn_->prepare("SELECT name, file_path, file_text, file_sha256, created_at_utc, notes, uuid FROM campaigns "
                          "WHERE id = ?",
                          "reading the campaign");
  c->bind(1, campaign_id);
  if (!c->step()) return std::nullopt;
  CampaignRecord out;
  out.id = campaign_id;
  out.name = col_text(*c, 0);
  out.file_path = col_text(*c, 1);
  out.file_text = col_text(*c, 2);
  out.file_sha256 = col_text(*c, 3);
  out.created_at_utc = col_text(*c, 4);
  out.notes = col_text(*c, 5);
  out.uuid = col_text(*c, 6);
  auto r = conn_->prepare("SELECT id FROM runs WHERE campaign_id = ? ORDER BY campaign_position, id",
              "reading the campaign's runs");
  r->bind(1, campaign_id);
  while (r->step()) out.run_ids.push_back(r->column_int(0));
  return out;
}

void ResultsReader::for_each_sample(std::int64_t run_id, const std::function<void(const SampleRow&)>& each) {
  // Column 9 is the highest pack with a voltage in the row (2 when packs 3-8
  // are NULL, as in every two-pack run), worked out inside SQLite: a row costs
  // one call per pack it has rather than one per pack column.
  std::string sql =
      "SELECT time_s, set_current_a, cycler_current_a, battery_current_a, string_voltage_v, relay_closed, "
      "parasitic_resistance_ohm, pack1_voltage_v, pack2_voltage_v, " + highest_pack_sql();
  for (std::size_t k = 3; k <= kMaxPacksPerString; ++k) sql += fmt::format(", pack{}_voltage_v", k);
  sql += " FROM samples WHERE run_id = ? ORDER BY time_s, rowid";
  auto s = conn_->prepare(sql, "reading the samples");
  s->bind(1, run_id);
  SampleRow r;
  while (s->step()) {
    r.time_s = col(*s, 0);
    r.set_current_a = col(*s, 1);
    r.cycler_current_a = col(*s, 2);
    r.battery_current_a = col(*s, 3);
    r.string_voltage_v = col(*s, 4);
    r.relay_closed = s->column_int(5) != 0;
    r.parasitic_resistance_ohm = col(*s, 6);
    r.pack_voltage_v[0] = col(*s, 7);
    r.pack_voltage_v[1] = col(*s, 8);
    const auto present = static_cast<std::size_t>(s->column_int(9));
    for (std::size_t k = 2; k < r.pack_voltage_v.size(); ++k) {
      r.pack_voltage_v[k] = k < present ? col(*s, 8 + static_cast<int>(k)) : kNoValue;
    }
    each(r);
  }
}

std::vector<SampleRow> ResultsReader::samples(std::int64_t run_id) {
  std::vector<SampleRow> out;
  for_each_sample(run_id, [&](const SampleRow& r) { out.push_back(r); });
  return out;
}

void ResultsReader::for_each_estimate(std::int64_t analysis_id, const std::function<void(const EstimateRow&)>& each,
                                      EstimateColumns columns) {
  const bool all = columns == EstimateColumns::kAll;
  auto s = conn_->prepare(all ? "SELECT time_s, pack, soc, soc_std, voltage_est_v, innovation_v, nis FROM estimates "
                    "WHERE analysis_id = ? ORDER BY time_s, pack, rowid"  // estimates_by_analysis: no sort
                  : "SELECT time_s, pack, soc, soc_std FROM estimates "
                    "WHERE analysis_id = ? ORDER BY time_s, pack, rowid",
              "reading the estimates");
  s->bind(1, analysis_id);
  EstimateRow r;
  while (s->step()) {
    r.time_s = col(*s, 0);
    r.pack = static_cast<int>(s->column_int(1));
    r.soc = col(*s, 2);
    r.soc_std = col(*s, 3);
    if (all) {
      r.voltage_est_v = col(*s, 4);
      r.innovation_v = col(*s, 5);
      r.nis = col(*s, 6);
    }
    each(r);
  }
}

std::vector<PredictionRow> ResultsReader::predictions(std::int64_t analysis_id) {
  auto s = conn_->prepare("SELECT rowid, time_s, pack, soc_eom_min, soc_eom_median, soc_eom_max, eod_time_min_s, "
              "eod_time_median_s, eod_time_max_s, verdict, probability_complete "
              "FROM predictions WHERE analysis_id = ? ORDER BY time_s, pack, rowid",
              "reading the predictions");
  s->bind(1, analysis_id);
  std::vector<PredictionRow> out;
  while (s->step()) {
    PredictionRow r;
    r.time_s = col(*s, 1);
    if (!s->is_null(2)) r.pack = static_cast<int>(s->column_int(2));
    r.soc_eom_min = col(*s, 3);
    r.soc_eom_median = col(*s, 4);
    r.soc_eom_max = col(*s, 5);
    r.eod_time_min_s = col(*s, 6);
    r.eod_time_median_s = col(*s, 7);
    r.eod_time_max_s = col(*s, 8);
    r.verdict = parse_column(*s, 9, &parse_verdict, path(), "predictions", "verdict", s->column_int(0), kVerdicts);
    r.probability_complete = col(*s, 10);
    out.push_back(r);
  }
  return out;
}

void ResultsReader::for_each_parasitic(std::int64_t analysis_id, const std::function<void(const ParasiticRow&)>& each) {
  auto s = conn_->prepare("SELECT time_s, i_p_a, R_p_ohm, R_p_median_ohm, episode FROM parasitic_estimates "
              "WHERE analysis_id = ? ORDER BY time_s, rowid",
              "reading the parasitic estimates");
  s->bind(1, analysis_id);
  ParasiticRow r;
  while (s->step()) {
    r.time_s = col(*s, 0);
    r.i_p_a = col(*s, 1);
    r.R_p_ohm = col(*s, 2);
    r.R_p_median_ohm = col(*s, 3);
    r.episode = s->is_null(4) ? 0 : static_cast<int>(s->column_int(4));
    each(r);
  }
}

std::vector<EventRow> ResultsReader::events(std::int64_t run_id, std::int64_t analysis_id) {
  auto s = conn_->prepare("SELECT rowid, time_s, kind, detail FROM events WHERE run_id = ? "
              "AND (analysis_id IS NULL OR analysis_id = ?) ORDER BY time_s, rowid",
              "reading the events");
  s->bind(1, run_id).bind(2, analysis_id);
  std::vector<EventRow> out;
  while (s->step()) {
    out.push_back({col(*s, 1),
                   parse_column(*s, 2, &parse_event_kind, path(), "events", "kind", s->column_int(0), kEventKinds),
                   col_text(*s, 3)});
  }
  return out;
}

}  // namespace hilstand::store
