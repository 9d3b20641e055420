#include "store/tables.h"

#include <fmt/format.h>

#include <algorithm>
#include <stdexcept>

#include "records/records.h"

namespace hilstand::store {
namespace {

using enum ColumnType;

// The text of every value an enum column may hold, from the enum's own table
// (all_outcomes() and the like): what its CHECK clause allows.
template <auto all_values>
std::vector<std::string_view> texts() {
  std::vector<std::string_view> v;
  for (const auto value : all_values()) v.push_back(to_string(value));
  return v;
}

constexpr Column kId{.name = "id", .type = kInteger, .primary_key = true};
constexpr Column kRunId{.name = "run_id", .type = kInteger, .not_null = true, .references = "runs(id)"};
constexpr Column kTime{.name = "time_s", .type = kReal, .not_null = true};
constexpr Column kAnalysisId{.name = "analysis_id", .type = kInteger, .references = "analyses(id)"};
constexpr Column empty_text(std::string_view name) {
  return {.name = name, .type = kText, .not_null = true, .default_sql = "''"};
}
constexpr Column text(std::string_view name) { return {.name = name, .type = kText, .not_null = true}; }
constexpr Column real(std::string_view name) { return {.name = name, .type = kReal}; }

const Column kCampaigns[] = {
    kId,
    text("name"),
    empty_text("file_path"),
    empty_text("file_text"),
    empty_text("file_sha256"),
    text("created_at_utc"),
    empty_text("notes"),
    {.name = "uuid"},
};

const Column kRuns[] = {
    kId,
    {.name = "campaign_id", .type = kInteger, .references = "campaigns(id)"},
    {.name = "campaign_position", .type = kInteger},
    text("experiment_name"),
    text("experiment_path"),
    text("experiment_text"),
    text("experiment_sha256"),
    text("hilstand_version"),
    text("stand_identity"),
    text("started_at_utc"),
    {.name = "ended_at_utc", .set_at_end = true},
    {.name = "outcome", .not_null = true, .default_sql = "'running'", .allowed = texts<all_outcomes>, .set_at_end = true},
    {.name = "reason", .not_null = true, .default_sql = "''", .set_at_end = true},
    {.name = "settings_json", .not_null = true, .default_sql = "'{}'"},
    {.name = "seed", .type = kInteger},
    {.name = "uuid"},
    empty_text("stand_host"),
    // Known once the stand is prepared: written with the header when it is,
    // and with the end (which keeps the header's when it has none).
    empty_text("cycler_serial"),
    {.name = "channel", .type = kInteger},
    // Schema version 8: what queries filter a run on, from its record.
    {.name = "profile_end_s", .type = kReal},
    {.name = "prediction_interval_s", .type = kReal},
    // Why it ended, as a kind (records.h, EndKind); '' while running.
    {.name = "end_kind", .not_null = true, .default_sql = "''", .allowed = texts<all_end_kinds>, .set_at_end = true},
};

const Column kAnalyses[] = {
    kId,
    kRunId,
    text("name"),
    {.name = "kind", .not_null = true, .allowed = texts<all_analysis_kinds>},
    text("created_at_utc"),
    {.name = "settings_json", .not_null = true, .default_sql = "'{}'"},
    text("hilstand_version"),
    empty_text("notes"),
};

const Column kSamples[] = {
    kRunId,
    kTime,
    real("set_current_a"),
    real("cycler_current_a"),
    real("battery_current_a"),
    real("string_voltage_v"),
    real("pack1_voltage_v"),
    real("pack2_voltage_v"),
    {.name = "relay_closed", .type = kInteger, .not_null = true, .default_sql = "0"},
    real("parasitic_resistance_ohm"),
    real("pack3_voltage_v"),
    real("pack4_voltage_v"),
    real("pack5_voltage_v"),
    real("pack6_voltage_v"),
    real("pack7_voltage_v"),
    real("pack8_voltage_v"),
};

const Column kEvents[] = {
    kRunId, kTime, text("kind"), empty_text("detail"), kAnalysisId,
};

const Column kEstimates[] = {
    kRunId,
    kTime,
    {.name = "pack", .type = kInteger, .not_null = true},
    real("soc"),
    real("soc_std"),
    real("voltage_est_v"),
    real("innovation_v"),
    real("nis"),
    kAnalysisId,
};

const Column kPredictions[] = {
    kRunId,
    kTime,
    {.name = "pack", .type = kInteger},
    real("soc_eom_min"),
    real("soc_eom_median"),
    real("soc_eom_max"),
    real("eod_time_min_s"),
    real("eod_time_median_s"),
    real("eod_time_max_s"),
    text("verdict"),
    real("probability_complete"),
    kAnalysisId,
};

const Column kParasitic[] = {
    kRunId,       kTime, real("i_p_a"), real("R_p_ohm"), real("R_p_median_ohm"),
    kAnalysisId, {.name = "episode", .type = kInteger},
};

const Column kSteps[] = {
    kRunId,
    {.name = "step_index", .type = kInteger, .not_null = true},
    text("name"),
    text("kind"),
    {.name = "started_s", .type = kReal, .not_null = true},
    {.name = "ended_s", .type = kReal, .not_null = true},
    text("end_reason"),
    real("charge_c"),
};

const Column kInputFiles[] = {
    {.name = "sha256", .primary_key = true},
    {.name = "size_bytes", .type = kInteger, .not_null = true},
    {.name = "content", .type = kBlob, .not_null = true},
};

const Column kRunInputs[] = {
    kRunId,
    text("role"),
    text("path"),
    {.name = "sha256", .not_null = true, .references = "input_files(sha256)"},
};

const Column kForwarding[] = {
    {.name = "run_id", .type = kInteger, .references = "runs(id)", .primary_key = true},
    text("target"),
    {.name = "end_forwarded", .type = kInteger, .not_null = true, .default_sql = "0"},
    text("updated_at_utc"),
};

const Table kTables[] = {
    {"campaigns", kCampaigns},
    {"runs", kRuns},
    {"analyses", kAnalyses, TableKind::kRecord, "UNIQUE (run_id, name)"},
    {"samples", kSamples, TableKind::kRunRows},
    {"events", kEvents, TableKind::kRunRows},
    {"estimates", kEstimates, TableKind::kRunRows},
    {"predictions", kPredictions, TableKind::kRunRows},
    {"parasitic_estimates", kParasitic, TableKind::kRunRows},
    {"steps", kSteps, TableKind::kRecord, "PRIMARY KEY (run_id, step_index)"},
    {"input_files", kInputFiles},
    {"run_inputs", kRunInputs, TableKind::kRecord, "PRIMARY KEY (run_id, role, path)"},
    {"forwarding", kForwarding, TableKind::kJournal},
};

}  // namespace

int Table::index_of(std::string_view column) const {
  for (std::size_t i = 0; i < columns.size(); ++i) {
    if (columns[i].name == column) return static_cast<int>(i);
  }
  return -1;
}

std::vector<std::string_view> Table::names(std::span<const std::string_view> except) const {
  std::vector<std::string_view> out;
  for (const Column& c : columns) {
    if (std::find(except.begin(), except.end(), c.name) == except.end()) out.push_back(c.name);
  }
  return out;
}

std::string Table::column_list(std::span<const std::string_view> except) const {
  std::string s;
  for (const std::string_view n : names(except)) s += fmt::format("{}{}", s.empty() ? "" : ", ", n);
  return s;
}

std::span<const Table> tables() { return kTables; }

const Table& table(std::string_view name) {
  for (const Table& t : kTables) {
    if (t.name == name) return t;
  }
  throw std::invalid_argument(fmt::format("a results database has no table '{}'", name));
}

std::string check_clause(const Column& c) {
  if (!c.allowed) return {};
  std::string values;
  for (const std::string_view v : c.allowed()) values += fmt::format("{}'{}'", values.empty() ? "" : ", ", v);
  return fmt::format("CHECK ({} IN ({}))", c.name, values);
}

}  // namespace hilstand::store
