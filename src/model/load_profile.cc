#include "model/load_profile.h"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>

#include "common/error.h"

namespace hilstand {

double LoadProfile::nominal_step_s() const {
  std::vector<double> steps;
  steps.reserve(time_s.size());
  // A repeated time (an instantaneous change) is no step.
  for (std::size_t i = 1; i < time_s.size(); ++i) {
    if (time_s[i] > time_s[i - 1]) steps.push_back(time_s[i] - time_s[i - 1]);
  }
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
  const std::size_t t_col = table.require_column("time_s");
  std::size_t v_col = 0;
  LoadProfile::Kind kind = LoadProfile::Kind::kCurrent;
  if (auto c = table.find_column("current_a")) {
    v_col = *c;
  } else if (auto w = table.find_column("power_w")) {
    v_col = *w;
    kind = LoadProfile::Kind::kPower;
  } else {
    throw InputError(table.path, 1, fmt::format("a profile needs a 'current_a' or a 'power_w' column (it has: {})",
                                                fmt::join(table.columns, ", ")));
  }
  std::vector<double> time, value;
  time.reserve(table.rows.size());
  value.reserve(table.rows.size());
  for (const auto& row : table.rows) {
    time.push_back(row[t_col]);
    value.push_back(row[v_col]);
  }
  return profile_from_series(table.path, kind, std::move(time), std::move(value), table.row_lines);
}

LoadProfile profile_from_series(const std::string& path, LoadProfile::Kind kind, std::vector<double> time_s,
                                std::vector<double> value, const std::vector<std::int64_t>& lines) {
  LoadProfile p;
  p.path = path;
  p.kind = kind;
  if (time_s.size() < 2) throw InputError(path, 0, "a profile needs at least two samples");
  auto line_of = [&](std::size_t i) { return i < lines.size() ? lines[i] : static_cast<std::int64_t>(0); };
  std::vector<std::string> problems;
  for (std::size_t i = 0; i < time_s.size(); ++i) {
    const double t = time_s[i];
    const double v = value[i];
    if (!std::isfinite(t) || !std::isfinite(v)) {
      problems.push_back(fmt::format("{}:{}: non-finite value", path, line_of(i)));
    } else if (i > 0 && t < time_s[i - 1]) {
      problems.push_back(fmt::format("{}:{}: time_s {} goes back (previous {}); a row may repeat the previous "
                                     "time (an instantaneous change), not go back",
                                     path, line_of(i), t, time_s[i - 1]));
    }
  }
  p.time_s = std::move(time_s);
  p.value = std::move(value);
  if (problems.empty() && !(p.time_s.back() > p.time_s.front())) {
    problems.push_back(fmt::format("{}:{}: every sample is at time_s {}: a profile needs a duration", path,
                                   line_of(p.time_s.size() - 1), p.time_s.front()));
  }
  if (problems.empty()) {
    // Every row against the smallest step, not the median: with few rows the
    // median is itself a gap (0, 0.1, 1e9 has median step 1e9). A repeated
    // time is an instantaneous change (the later row holds from that time on,
    // see value_at), not a step: the smallest step is the smallest that is not 0.
    std::size_t finest = 0;
    for (std::size_t i = 1; i < p.time_s.size(); ++i) {
      const double gap = p.time_s[i] - p.time_s[i - 1];
      if (gap > 0 && (finest == 0 || gap < p.time_s[finest] - p.time_s[finest - 1])) finest = i;
    }
    const double step = p.time_s[finest] - p.time_s[finest - 1];
    for (std::size_t i = 1; i < p.time_s.size(); ++i) {
      const double gap = p.time_s[i] - p.time_s[i - 1];
      if (gap > 1.5 * step) {
        problems.push_back(fmt::format("{}:{}: gap of {:.3f} s before this sample (the profile steps every {:.3f} s, "
                                       "line {}; every step must be within 1.5x of that)",
                                       path, line_of(i), gap, step, line_of(finest)));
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
