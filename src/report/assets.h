#pragma once
// The files every report inlines, compiled into the library at build time by
// cmake/report_assets.cmake (nothing is fetched when a report is built or viewed).

#include <string_view>

namespace hilstand::report::assets {

extern const std::string_view kUplotJs;       // third_party/uplot/uPlot.iife.min.js
extern const std::string_view kUplotCss;      // third_party/uplot/uPlot.min.css
extern const std::string_view kUplotLicense;  // third_party/uplot/LICENSE
extern const std::string_view kReportJs;      // src/report/report.js
extern const std::string_view kReportCss;     // src/report/report.css
extern const std::string_view kFitReportJs;   // src/report/fit_report.js

}  // namespace hilstand::report::assets
