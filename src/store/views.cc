#include "store/views.h"

#include <fmt/format.h>

#include <array>
#include <string_view>

#include "common/packs.h"

namespace hilstand::store {
namespace {

struct View {
  std::string_view name;
  std::string_view sql;  // the SELECT; {rp_episodes} stands for the dialect's expression
};

// In creation order: a view comes after those it reads.
constexpr std::array kViews = {
    // The live analysis only, as every table read before version 3.
    View{"live_estimates",
         "SELECT e.* FROM estimates e JOIN analyses a ON a.id = e.analysis_id AND a.kind = 'live'"},
    View{"live_predictions",
         "SELECT p.* FROM predictions p JOIN analyses a ON a.id = p.analysis_id AND a.kind = 'live'"},
    View{"live_parasitic_estimates",
         "SELECT q.* FROM parasitic_estimates q JOIN analyses a ON a.id = q.analysis_id AND a.kind = 'live'"},
    // Per analysis and episode: its span and its last median estimate.
    View{"parasitic_episodes", R"sql(
SELECT q.analysis_id, q.episode, MIN(q.time_s) AS first_time_s, MAX(q.time_s) AS last_time_s,
       (SELECT q2.R_p_median_ohm FROM parasitic_estimates q2
          WHERE q2.analysis_id = q.analysis_id AND q2.episode = q.episode AND q2.R_p_median_ohm IS NOT NULL
          ORDER BY q2.time_s DESC LIMIT 1) AS R_p_ohm
FROM parasitic_estimates q WHERE q.episode IS NOT NULL
GROUP BY q.analysis_id, q.episode)sql"},
    // What each analysis concluded, side by side (hilstand show).
    View{"analysis_summary", R"sql(
SELECT
  a.id, a.run_id, a.name, a.kind, a.created_at_utc, a.hilstand_version, a.settings_json,
  (SELECT COUNT(*) FROM estimates e WHERE e.analysis_id = a.id) AS estimate_count,
  (SELECT COUNT(*) FROM predictions p WHERE p.analysis_id = a.id) AS prediction_count,
  (SELECT COUNT(*) FROM parasitic_estimates q WHERE q.analysis_id = a.id) AS parasitic_count,
  (SELECT MIN(e.soc) FROM estimates e
     WHERE e.analysis_id = a.id
       AND e.time_s = (SELECT MAX(e2.time_s) FROM estimates e2 WHERE e2.analysis_id = a.id)) AS final_soc,
  (SELECT MIN(p.time_s) FROM predictions p WHERE p.analysis_id = a.id AND p.verdict = 'unsafe') AS first_unsafe_time_s,
  (SELECT MIN(v.time_s) FROM events v WHERE v.analysis_id = a.id AND v.kind = 'detection') AS first_detection_time_s,
  -- The latest episode's last median; with no episode recorded, the last median.
  (SELECT q.R_p_median_ohm FROM parasitic_estimates q WHERE q.analysis_id = a.id
     ORDER BY q.episode IS NOT NULL DESC, q.episode DESC, q.time_s DESC LIMIT 1) AS rp_estimate_ohm,
  {rp_episodes} AS rp_episodes,
  (SELECT COUNT(*) FROM parasitic_episodes pe WHERE pe.analysis_id = a.id) AS rp_episode_count
FROM analyses a)sql"},
    // One row per run, from its live analysis, with whose it is (host, stand, channel).
    View{"run_summary", R"sql(
SELECT
  r.id                AS id,
  r.campaign_id       AS campaign_id,
  r.campaign_position AS campaign_position,
  r.experiment_name   AS experiment_name,
  r.outcome           AS outcome,
  r.reason            AS reason,
  r.started_at_utc    AS started_at_utc,
  r.ended_at_utc      AS ended_at_utc,
  r.seed              AS seed,
  (SELECT MAX(s.time_s) FROM samples s WHERE s.run_id = r.id) AS duration_s,
  (SELECT COUNT(*) FROM samples s WHERE s.run_id = r.id) AS sample_count,
  s.final_soc, s.first_unsafe_time_s,
  (SELECT MIN(v.time_s) FROM events v WHERE v.run_id = r.id AND v.kind = 'detection'
     AND (v.analysis_id IS NULL OR v.analysis_id = s.id)) AS first_detection_time_s,
  (SELECT MIN(v.time_s) FROM events v WHERE v.run_id = r.id AND v.kind = 'cutoff') AS cutoff_time_s,
  s.rp_estimate_ohm, s.rp_episodes, s.rp_episode_count,
  r.uuid, r.stand_host, r.stand_identity, r.cycler_serial, r.channel
FROM runs r LEFT JOIN analysis_summary s ON s.run_id = r.id AND s.kind = 'live')sql"},
    View{"campaign_summary", R"sql(
SELECT
  c.id, c.name, c.created_at_utc,
  (SELECT COUNT(*) FROM runs r WHERE r.campaign_id = c.id) AS runs,
  (SELECT COUNT(*) FROM runs r WHERE r.campaign_id = c.id AND r.outcome = 'completed') AS completed,
  (SELECT COUNT(*) FROM runs r WHERE r.campaign_id = c.id
     AND r.outcome IN ('aborted', 'failed', 'interrupted', 'unsafe_stop')) AS not_completed
FROM campaigns c)sql"},
    View{"event_log", R"sql(
SELECT v.run_id, r.experiment_name, v.time_s, v.kind, v.detail
FROM events v JOIN runs r ON r.id = v.run_id)sql"},
    // One row per pack of a sample, for queries over any number of packs.
    View{"sample_pack_voltages", ""},
};

// The episodes of a parasitic load as text: "9.52 ohm 120.0-300.0 s; ...".
constexpr std::string_view kRpEpisodesSqlite = R"sql((SELECT group_concat(x.line, '; ') FROM (
     SELECT printf('%#.3g ohm %.1f-%.1f s', pe.R_p_ohm, pe.first_time_s, pe.last_time_s) AS line
     FROM parasitic_episodes pe WHERE pe.analysis_id = a.id ORDER BY pe.episode) x))sql";
constexpr std::string_view kRpEpisodesPostgres =
    R"sql((SELECT string_agg(format('%s ohm %s-%s s', hilstand_g3(pe.R_p_ohm), round(pe.first_time_s::numeric, 1),
                            round(pe.last_time_s::numeric, 1)), '; ' ORDER BY pe.episode)
     FROM parasitic_episodes pe WHERE pe.analysis_id = a.id))sql";

std::string sample_pack_voltages_sql() {
  std::string sql;
  for (std::size_t k = 1; k <= kMaxPacksPerString; ++k) {
    if (k > 1) sql += "\nUNION ALL ";
    sql += fmt::format("SELECT run_id, time_s, {0}{1}, pack{0}_voltage_v{2} FROM samples WHERE pack{0}_voltage_v IS NOT NULL",
                       k, k == 1 ? " AS pack" : "", k == 1 ? " AS voltage_v" : "");
  }
  return sql;
}

}  // namespace

std::string drop_views_sql(SqlDialect dialect) {
  std::string sql;
  for (auto v = kViews.rbegin(); v != kViews.rend(); ++v) {
    sql += fmt::format("DROP VIEW IF EXISTS {}{};\n", v->name, dialect == SqlDialect::kPostgres ? " CASCADE" : "");
  }
  return sql;
}

std::string create_views_sql(SqlDialect dialect) {
  const std::string_view rp_episodes = dialect == SqlDialect::kSqlite ? kRpEpisodesSqlite : kRpEpisodesPostgres;
  std::string sql;
  for (const View& v : kViews) {
    std::string select = v.name == "sample_pack_voltages" ? sample_pack_voltages_sql() : std::string(v.sql);
    if (const auto at = select.find("{rp_episodes}"); at != std::string::npos) {
      select.replace(at, std::string_view("{rp_episodes}").size(), rp_episodes);
    }
    sql += fmt::format("CREATE VIEW {} AS {};\n", v.name, select);
  }
  return sql;
}

}  // namespace hilstand::store
