#include "model/load_profile.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "common/error.h"

namespace hilstand {

double LoadProfile::nominal_step_s() const {
  std::vector<double> steps;
  steps.reserve(time_s.size());
  for (std::size_t i = 1; i < time_s.size(); ++i) steps.push_back(time_s[i] - time_s[i - 1]);
  if (steps.empty()) return 0.0;
  std::nth_element(steps.begin(), steps.begin() + steps.size() / 2, steps.end());
  return steps[steps.size() / 2];
}

double LoadProfile::value_at(double t_s) const {
  const auto it = std::upper_bound(time_s.begin(), time_s.end(), t_s);
  if (it == time_s.begin()) return value.front();
  return value[static_cast<std::size_t>(it - time_s.begin()) - 1];
}

LoadProfile profile_from_table(const NumericTable& table) {
  LoadProfile p;
  p.path = table.path;
  const std::size_t t_col = table.require_column("time_s");
  std::size_t v_col = 0;
  if (auto c = table.find_column("current_a")) {
    v_col = *c;
    p.kind = LoadProfile::Kind::kCurrent;
  } else if (auto w = table.find_column("power_w")) {
    v_col = *w;
    p.kind = LoadProfile::Kind::kPower;
  } else {
    throw InputError(table.path, 1, fmt::format("a profile needs a 'current_a' or a 'power_w' column (it has: {})",
                                                fmt::join(table.columns, ", ")));
  }
  if (table.rows.size() < 2) throw InputError(table.path, 0, "a profile needs at least two samples");
  std::vector<std::string> problems;
  for (std::size_t i = 0; i < table.rows.size(); ++i) {
    const double t = table.rows[i][t_col];
    const double v = table.rows[i][v_col];
    const auto line = table.row_lines[i];
    if (!std::isfinite(t) || !std::isfinite(v)) {
      problems.push_back(fmt::format("{}:{}: non-finite value", table.path, line));
    } else if (i > 0 && !(t > p.time_s.back())) {
      problems.push_back(fmt::format("{}:{}: time_s {} does not increase (previous {})", table.path, line, t,
                                     p.time_s.back()));
    }
    p.time_s.push_back(t);
    p.value.push_back(v);
  }
  if (problems.empty()) {
    // Every row against the smallest step, not the median: with few rows the
    // median is itself a gap (0, 0.1, 1e9 has median step 1e9).
    std::size_t finest = 1;
    for (std::size_t i = 2; i < p.time_s.size(); ++i) {
      if (p.time_s[i] - p.time_s[i - 1] < p.time_s[finest] - p.time_s[finest - 1]) finest = i;
    }
    const double step = p.time_s[finest] - p.time_s[finest - 1];
    for (std::size_t i = 1; i < p.time_s.size(); ++i) {
      const double gap = p.time_s[i] - p.time_s[i - 1];
      if (gap > 1.5 * step) {
        problems.push_back(fmt::format("{}:{}: gap of {:.3f} s before this sample (the profile steps every {:.3f} s, "
                                       "line {}; every step must be within 1.5x of that)",
                                       table.path, table.row_lines[i], gap, step, table.row_lines[finest]));
      }
    }
  }
  if (!problems.empty()) {
    std::string message = fmt::format("invalid profile ({} problem{}):", problems.size(), problems.size() == 1 ? "" : "s");
    for (std::size_t i = 0; i < problems.size() && i < 10; ++i) message += "\n  " + problems[i];
    if (problems.size() > 10) message += fmt::format("\n  ... and {} more", problems.size() - 10);
    throw InputError(message);
  }
  return p;
}

LoadProfile load_profile(const std::string& path) { return profile_from_table(read_numeric_table(path)); }

}  // namespace hilstand
