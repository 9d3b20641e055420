#include "report/html_report.h"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <cmath>
#include <filesystem>
#include <optional>
#include <string_view>

#include "report/assets.h"
#include "report/html_text.h"
#include "report/plan_power.h"

namespace hilstand::report {
namespace {

using nlohmann::json;

// Rounded to `decimals`, NaN as null: a third of the size of full precision,
// and finer than any instrument the stand has.
json rounded(const std::vector<double>& v, int decimals) {
  const double scale = std::pow(10.0, decimals);
  json a = json::array();
  auto& arr = a.get_ref<json::array_t&>();
  arr.reserve(v.size());
  for (double x : v) {
    if (std::isfinite(x)) {
      arr.emplace_back(std::round(x * scale) / scale);
    } else {
      arr.emplace_back(nullptr);
    }
  }
  return a;
}

json number_or_null(double x) { return std::isfinite(x) ? json(x) : json(nullptr); }
template <typename T>
json optional_or_null(const std::optional<T>& v) {
  return v ? json(*v) : json(nullptr);
}

json verdict_texts(const std::vector<Verdict>& v) {
  json a = json::array();
  for (const Verdict x : v) a.push_back(std::string(to_string(x)));
  return a;
}

json tally_json(const VerdictTally& t) { return {{"right", t.right}, {"wrong", t.wrong}, {"undecided", t.undecided}}; }

json eod_json(const EodMetrics& m) {
  json points = json::array();
  for (const auto& p : m.points) {
    points.push_back({{"time_s", p.time_s},
                      {"eod_median_s", number_or_null(p.eod_median_s)},
                      {"error_s", number_or_null(p.error_s)},
                      {"true_rul_s", p.true_rul_s},
                      {"predicted_rul_s", number_or_null(p.predicted_rul_s)},
                      {"relative_error", number_or_null(p.relative_error)},
                      {"in_alpha_cone", p.in_alpha_cone},
                      {"in_ph_bounds", p.in_ph_bounds},
                      {"bounds_contain_truth", p.bounds_contain_truth}});
  }
  return {{"true_eod_s", m.true_eod_s},
          {"alpha", m.options.alpha},
          {"lambda", m.options.lambda},
          {"ph_alpha", m.options.ph_alpha},
          {"t_lambda_s", optional_or_null(m.t_lambda_s)},
          {"t_lambda_prediction_s", optional_or_null(m.t_lambda_prediction_s)},
          {"alpha_lambda_ok", optional_or_null(m.alpha_lambda_ok)},
          {"prognostic_horizon_s", optional_or_null(m.prognostic_horizon_s)},
          {"ph_start_s", optional_or_null(m.ph_start_s)},
          {"mean_abs_error_s", number_or_null(m.mean_abs_error_s)},
          {"beyond_horizon", m.beyond_horizon},
          {"points", points}};
}

json run_metrics_json(const RunData& r) {
  const auto& m = r.metrics;
  json j = {{"run_id", r.info.id},
            {"name", r.info.name},
            {"analysis_id", r.info.analysis_id},
            {"analysis", r.info.analysis_name},
            {"outcome", std::string(to_string(r.info.outcome))},
            {"result", to_string(m.result)},
            {"cutoff_time_s", optional_or_null(r.cutoff_time_s)},
            {"first_unsafe_s", optional_or_null(m.first_unsafe_s)},
            {"predictions", r.predictions.time_s.size()},
            {"verdicts", tally_json(m.verdicts)},
            {"eod", m.eod ? eod_json(*m.eod) : json(nullptr)}};
  return j;
}

json calibration_json(const Calibration& c) {
  json bins = json::array();
  for (const auto& b : c.bins) {
    bins.push_back({{"lower", b.lower},
                    {"upper", b.upper},
                    {"count", b.count},
                    {"mean_probability", number_or_null(b.mean_probability)},
                    {"observed_fraction", number_or_null(b.observed_fraction)}});
  }
  return {{"count", c.count}, {"brier_score", number_or_null(c.brier_score)}, {"bins", bins}};
}

// The packs of a run in words: "B1 edge540-pack.toml (q_max 23686 C, R_s
// 0.0190 ohm), ...; initial SOC 1"; empty when its record names none.
std::string describe_battery(const records::RunRecord& r) {
  std::vector<std::string> words;
  for (std::size_t k = 0; k < r.packs.size(); ++k) {
    const records::RunRecordPack& p = r.packs[k];
    words.push_back(fmt::format("B{} {} (q_max {:.0f} C, R_s {:.4f} ohm)", k + 1,
                                std::filesystem::path(p.battery_path).filename().string(), p.q_max_c, p.R_s_ohm));
  }
  if (words.empty()) return {};
  return fmt::format("{}; initial SOC {}", fmt::join(words, ", "), r.initial_soc);
}

json run_json(const RunData& r) {
  const auto& i = r.info;
  json info = {{"id", i.id},
               {"campaign_id", optional_or_null(i.campaign_id)},
               {"campaign_position", optional_or_null(i.campaign_position)},
               {"campaign_name", i.campaign_name},
               {"name", i.name},
               {"experiment_path", i.experiment_path},
               {"experiment_sha256", i.experiment_sha256},
               {"experiment_text", i.experiment_text},
               {"hilstand_version", i.hilstand_version},
               {"stand_identity", i.stand_identity},
               {"started_at_utc", i.started_at_utc},
               {"ended_at_utc", i.ended_at_utc},
               {"outcome", std::string(to_string(i.outcome))},
               {"reason", i.reason},
               {"seed", optional_or_null(i.seed)}};
  // The run's record as this hilstand reads it (records/run_record.h); an
  // object with nothing in it when the run holds none that reads.
  const std::optional<records::RunRecord> record = stored_record(i);
  info["settings"] = record ? json::parse(records::to_json(*record)) : json::object();
  info["battery"] = record ? describe_battery(*record) : std::string();
  json analysis_settings = json::parse(i.analysis_settings_json, nullptr, false);
  info["analysis"] = {{"id", i.analysis_id},
                      {"name", i.analysis_name},
                      {"kind", to_string(i.analysis_kind)},
                      {"created_at_utc", i.analysis_created_at_utc},
                      {"count", i.analysis_count},
                      {"settings", analysis_settings.is_discarded() ? json::object() : analysis_settings}};

  const auto& s = r.samples;
  json samples = {{"t", rounded(s.time_s, 3)},
                  {"i", rounded(s.battery_current_a, 4)},
                  {"rp", rounded(s.parasitic_resistance_ohm, 4)}};
  for (std::size_t k = 0; k < s.pack_voltage_v.size(); ++k) {
    samples[fmt::format("v{}", k + 1)] = rounded(s.pack_voltage_v[k], 4);  // v1 .. vN, N >= 2
  }
  json estimates = json::array();
  for (const auto& e : r.estimates) {
    estimates.push_back({{"pack", e.pack}, {"t", rounded(e.time_s, 3)}, {"soc", rounded(e.soc, 6)},
                         {"std", rounded(e.soc_std, 6)}});
  }
  const auto& p = r.predictions;
  json predictions = {{"t", rounded(p.time_s, 3)},
                      {"soc_min", rounded(p.soc_eom_min, 6)},
                      {"soc_med", rounded(p.soc_eom_median, 6)},
                      {"soc_max", rounded(p.soc_eom_max, 6)},
                      {"eod_min", rounded(p.eod_min_s, 3)},
                      {"eod_med", rounded(p.eod_median_s, 3)},
                      {"eod_max", rounded(p.eod_max_s, 3)},
                      {"p", rounded(p.probability_complete, 6)},
                      {"verdict", verdict_texts(p.verdict)}};
  const auto& q = r.parasitic;
  json parasitic = {{"t", rounded(q.time_s, 3)},
                    {"i_p", rounded(q.i_p_a, 6)},
                    {"r_p", rounded(q.R_p_ohm, 5)},
                    {"r_p_med", rounded(q.R_p_median_ohm, 5)},
                    {"episode", q.episode}};
  json episodes = json::array();
  for (const auto& e : r.episodes) {
    episodes.push_back({{"episode", e.episode},
                        {"t0", e.first_time_s},
                        {"t1", e.last_time_s},
                        {"r_p", optional_or_null(e.R_p_ohm)}});
  }
  const auto& w = r.power;
  json power = {{"measured_w", rounded(w.measured_w, 3)},
                {"measured_wh", rounded(w.measured_wh, 5)},
                {"predicted_w", rounded(w.predicted_w, 3)},
                {"predicted_wh", rounded(w.predicted_wh, 5)},
                {"lower_fraction", w.lower_fraction},
                {"upper_fraction", w.upper_fraction},
                {"flight_plan", w.flight_plan}};
  json events = json::array();
  for (const auto& e : r.events) {
    events.push_back({{"t", e.time_s}, {"kind", std::string(to_string(e.kind))}, {"detail", e.detail}});
  }
  return {{"info", info},
          {"samples", samples},
          {"estimates", estimates},
          {"predictions", predictions},
          {"parasitic", parasitic},
          {"episodes", episodes},
          {"power", power},
          {"events", events},
          {"cutoff_time_s", optional_or_null(r.cutoff_time_s)},
          {"detection_time_s", optional_or_null(r.detection_time_s)},
          {"metrics", run_metrics_json(r)}};
}

}  // namespace

std::string script_safe(std::string s) {
  std::string out;
  out.reserve(s.size());
  for (std::size_t k = 0; k < s.size(); ++k) {
    if (s[k] == '<' && k + 1 < s.size() && s[k + 1] == '/') {
      out += "<\\/";
      ++k;
    } else {
      out += s[k];
    }
  }
  return out;
}

std::string html_escape(std::string_view s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

nlohmann::json metrics_json(const ReportData& data) {
  json runs = json::array();
  for (const auto& r : data.runs) runs.push_back(run_metrics_json(r));
  return {{"alpha", data.metrics_options.alpha},
          {"lambda", data.metrics_options.lambda},
          {"ph_alpha", data.metrics_options.ph_alpha},
          {"runs", runs},
          {"verdicts", tally_json(data.verdicts)},
          {"calibration", calibration_json(data.calibration)}};
}

nlohmann::json report_json(const ReportData& data) {
  json runs = json::array();
  for (const auto& r : data.runs) runs.push_back(run_json(r));
  return {{"db_path", data.db_path},
          {"campaign_id", optional_or_null(data.campaign_id)},
          {"campaign_name", data.campaign_name},
          {"runs", runs},
          {"metrics", metrics_json(data)},
          {"warnings", data.warnings}};
}

void write_html_report(const ReportData& data, const HtmlOptions& options, std::ostream& out) {
  std::string title = options.title;
  if (title.empty()) {
    if (data.campaign_id) {
      title = fmt::format("Campaign {} {}", *data.campaign_id, data.campaign_name);
    } else {
      title = "Run";
      for (const auto& r : data.runs) title += fmt::format(" {} {}", r.info.id, r.info.name);
    }
    // A re-analysis says so in the title: it is not what the prognoser said during the run.
    if (!data.runs.empty() && data.runs.front().info.analysis_kind != AnalysisKind::kLive) {
      title += fmt::format(", analysis '{}'", data.runs.front().info.analysis_name);
    }
  }
  json meta = report_json(data);
  meta["generated_by"] = options.generated_by;
  meta["title"] = title;

  out << "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
      << "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
      // A report must never reach the network: forbid every fetch, allow only the inline code.
      << "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; script-src 'unsafe-inline'; "
         "style-src 'unsafe-inline'; img-src data: blob:\">\n"
      << "<title>" << html_escape(title) << "</title>\n"
      << "<style>\n" << assets::kUplotCss << "\n</style>\n"
      << "<style>\n" << assets::kReportCss << "\n</style>\n"
      << "</head>\n<body>\n<div id=\"report\">" << "<h1>" << html_escape(title) << "</h1>"
      << "<noscript>This report draws its charts with JavaScript; the data is in the JSON block of this file."
      << "</noscript></div>\n"
      << "<script id=\"report-data\" type=\"application/json\">" << script_safe(meta.dump()) << "</script>\n"
      << "<!-- uPlot, MIT licence:\n" << assets::kUplotLicense << "-->\n"
      << "<script>\n" << assets::kUplotJs << "\n</script>\n"
      << "<script>\n" << assets::kReportJs << "\n</script>\n"
      << "</body>\n</html>\n";
}

}  // namespace hilstand::report
