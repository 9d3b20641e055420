#pragma once
// The report of `hilstand fit`: the paper's Figs. 4-5 for each data set
// (measured and modelled terminal voltage over time, and the residual below)
// and the parameter table. One self-contained HTML file, like the run report:
// uPlot and the script inlined, the data embedded as JSON.

#include <ostream>
#include <string>
#include <vector>

namespace hilstand::report {

struct FitReportSet {
  std::string name;
  std::string source;
  std::string sha256;
  std::vector<double> time_s;
  std::vector<double> measured_v;
  std::vector<double> modelled_v;
  double rmse_v = 0;
};

struct FitReportParam {
  std::string name;
  std::string unit;
  double start = 0;
  double fitted = 0;
  double sigma = 0;  // NaN: not determined
  bool identifiable = true;
  std::string why;
};

struct FitReportData {
  std::string title;
  std::string generated_by;  // "hilstand 0.1.0"
  std::string solver;        // name, iterations, termination
  double start_rmse_v = 0;
  double rmse_v = 0;
  std::vector<FitReportSet> sets;
  std::vector<FitReportParam> params;
};

void write_fit_report(const FitReportData& data, std::ostream& out);

}  // namespace hilstand::report
