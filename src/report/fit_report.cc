#include "report/fit_report.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "report/assets.h"
#include "report/html_text.h"
#include "report/report_data.h"

namespace hilstand::report {
namespace {

using nlohmann::json;

json number_or_null(double v, double step) {
  if (!std::isfinite(v)) return nullptr;
  return std::round(v / step) * step;
}

// The points the page draws: every one up to kMaxPoints, else the run
// report's min/max decimation over all three series, so no peak of the
// voltage or the residual is lost.
constexpr std::size_t kMaxPoints = 4000;

json series(const std::vector<double>& v, const std::vector<std::size_t>& at, double step) {
  json a = json::array();
  for (std::size_t k : at) a.push_back(number_or_null(v[k], step));
  return a;
}

}  // namespace

void write_fit_report(const FitReportData& data, std::ostream& out) {
  json sets = json::array();
  for (const auto& s : data.sets) {
    std::vector<double> residual(s.time_s.size());
    for (std::size_t k = 0; k < residual.size(); ++k) residual[k] = s.modelled_v[k] - s.measured_v[k];
    const std::vector<std::size_t> at = decimation_indices({&s.measured_v, &s.modelled_v, &residual}, kMaxPoints);
    sets.push_back({{"name", s.name},
                    {"source", s.source},
                    {"sha256", s.sha256},
                    {"rmse_v", s.rmse_v},
                    {"rows", s.time_s.size()},
                    {"t", series(s.time_s, at, 1e-3)},
                    {"measured_v", series(s.measured_v, at, 1e-5)},
                    {"modelled_v", series(s.modelled_v, at, 1e-5)},
                    {"residual_v", series(residual, at, 1e-5)}});
  }
  json params = json::array();
  for (const auto& p : data.params) {
    params.push_back({{"name", p.name},
                      {"unit", p.unit},
                      {"start", p.start},
                      {"fitted", p.fitted},
                      {"sigma", std::isfinite(p.sigma) ? json(p.sigma) : json(nullptr)},
                      {"identifiable", p.identifiable},
                      {"why", p.why}});
  }
  const json meta = {{"title", data.title},         {"generated_by", data.generated_by},
                     {"solver", data.solver},       {"start_rmse_v", data.start_rmse_v},
                     {"rmse_v", data.rmse_v},       {"sets", sets},
                     {"params", params}};
  out << "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
      << "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
      << "<meta http-equiv=\"Content-Security-Policy\" content=\"default-src 'none'; script-src 'unsafe-inline'; "
         "style-src 'unsafe-inline'; img-src data: blob:\">\n"
      << "<title>" << html_escape(data.title) << "</title>\n"
      << "<style>\n" << assets::kUplotCss << "\n</style>\n"
      << "<style>\n" << assets::kReportCss << "\n</style>\n"
      << "</head>\n<body>\n<div id=\"report\"><h1>" << html_escape(data.title) << "</h1>"
      << "<noscript>This report draws its charts with JavaScript; the data is in the JSON block of this file."
      << "</noscript></div>\n"
      << "<script id=\"report-data\" type=\"application/json\">" << script_safe(meta.dump()) << "</script>\n"
      << "<!-- uPlot, MIT licence:\n" << assets::kUplotLicense << "-->\n"
      << "<script>\n" << assets::kUplotJs << "\n</script>\n"
      << "<script>\n" << assets::kFitReportJs << "\n</script>\n"
      << "</body>\n</html>\n";
}

}  // namespace hilstand::report
