# The files `hilstand report` inlines into every report, compiled into
# hilstand_report (see src/report/assets.h). Regenerated when any changes.
set(report_assets
  kUplotJs=${CMAKE_CURRENT_SOURCE_DIR}/third_party/uplot/uPlot.iife.min.js
  kUplotCss=${CMAKE_CURRENT_SOURCE_DIR}/third_party/uplot/uPlot.min.css
  kUplotLicense=${CMAKE_CURRENT_SOURCE_DIR}/third_party/uplot/LICENSE
  kReportJs=${CMAKE_CURRENT_SOURCE_DIR}/src/report/report.js
  kReportCss=${CMAKE_CURRENT_SOURCE_DIR}/src/report/report.css
  kFitReportJs=${CMAKE_CURRENT_SOURCE_DIR}/src/report/fit_report.js)
set(report_asset_paths "")
foreach(entry IN LISTS report_assets)
  string(REGEX REPLACE "^[^=]*=" "" path "${entry}")
  list(APPEND report_asset_paths "${path}")
endforeach()
set(report_assets_cc ${CMAKE_CURRENT_BINARY_DIR}/generated/report/assets.cc)
list(JOIN report_assets "|" report_assets_arg)  # a list cannot cross -D intact
add_custom_command(
  OUTPUT ${report_assets_cc}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${report_assets_cc} -DNAMESPACE=hilstand::report::assets
          -DHEADER=report/assets.h "-DFILES=${report_assets_arg}"
          -P ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_files.cmake
  DEPENDS ${report_asset_paths} ${CMAKE_CURRENT_SOURCE_DIR}/cmake/embed_files.cmake
  COMMENT "Embedding the report's JavaScript and CSS"
  VERBATIM)
target_sources(hilstand_report PRIVATE ${report_assets_cc})
