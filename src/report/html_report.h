#pragma once
// One self-contained HTML file from ReportData: uPlot and the page's script
// and styles inlined (src/report/assets.h), the data embedded as JSON, no
// network access when it is opened.

#include <ostream>
#include <string>

#include <nlohmann/json.hpp>

#include "report/report_data.h"

namespace hilstand::report {

struct HtmlOptions {
  std::string title;  // default: the campaign's or the runs' names
  std::string generated_by;  // e.g. "hilstand 0.3.0"
};

// The embedded data: one object per run with columnar arrays (times rounded
// to 1 ms, voltages to 0.1 mV, SOC to 1e-6; NaN written as null). See README.md.
nlohmann::json report_json(const ReportData& data);

// The metrics alone, as `hilstand metrics --format json` prints them.
nlohmann::json metrics_json(const ReportData& data);

void write_html_report(const ReportData& data, const HtmlOptions& options, std::ostream& out);

}  // namespace hilstand::report
