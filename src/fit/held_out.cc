#include "fit/held_out.h"

#include <fmt/format.h>

#include <cmath>

#include "common/error.h"

namespace hilstand::fit {
namespace {

HeldOutCase from_masked_fit(const DataSet& set, const BatteryParams& start, const FitOptions& options, std::string how) {
  HeldOutCase c;
  c.how = std::move(how);
  c.result = fit({set}, start, options);
  const SetResult& s = c.result.sets.front();
  c.fit_rmse_v = s.rmse_v;
  c.held_out_rmse_v = s.held_out_rmse_v;
  c.fitted_rows = s.fitted_rows;
  c.held_out_rows = s.held_out_rows;
  return c;
}

}  // namespace

HeldOutCase hold_out_tail(DataSet set, const BatteryParams& start, const FitOptions& options, double fraction) {
  const std::size_t n = set.time_s.size();
  const auto split = static_cast<std::size_t>(std::floor(fraction * double(n)));
  if (split < 2 || split >= n) throw InputError(fmt::format("hold_out_tail: fraction {} of {} rows leaves nothing to fit or to predict", fraction, n));
  set.held_out.assign(n, false);
  for (std::size_t k = split; k < n; ++k) set.held_out[k] = true;
  return from_masked_fit(set, start, options,
                         fmt::format("{}: fit rows 1..{} (t <= {} s), predict rows {}..{} carrying the state on",
                                     set.name, split, set.time_s[split - 1], split + 1, n));
}

HeldOutCase hold_out_alternate_blocks(DataSet set, const BatteryParams& start, const FitOptions& options,
                                      std::size_t blocks) {
  const std::size_t n = set.time_s.size();
  if (blocks < 2 || blocks > n / 2) throw InputError(fmt::format("hold_out_alternate_blocks: {} blocks of {} rows", blocks, n));
  set.held_out.assign(n, false);
  for (std::size_t k = 0; k < n; ++k) set.held_out[k] = (k * blocks / n) % 2 == 1;
  return from_masked_fit(set, start, options,
                         fmt::format("{}: {} blocks of about {} rows, fit blocks 1, 3, ..., predict blocks 2, 4, ... "
                                     "carrying the state on",
                                     set.name, blocks, n / blocks));
}

HeldOutCase hold_out_sets(const std::vector<DataSet>& train, const std::vector<DataSet>& test,
                          const BatteryParams& start, const FitOptions& options) {
  HeldOutCase c;
  std::string fitted, predicted;
  for (const auto& s : train) fitted += (fitted.empty() ? "" : ", ") + s.name;
  for (const auto& s : test) predicted += (predicted.empty() ? "" : ", ") + s.name;
  c.how = fmt::format("fit {}; predict {}", fitted, predicted);
  c.result = fit(train, start, options);
  c.fit_rmse_v = c.result.rmse_v;
  for (const auto& s : c.result.sets) c.fitted_rows += s.fitted_rows;
  double sum = 0;
  for (const auto& s : test) {
    if (!s.initial_soc) throw InputError(fmt::format("hold_out_sets: test set '{}' needs a known initial SOC", s.name));
    const auto v = simulate_voltage(c.result.fitted, s.time_s, s.current_a, initial_state(c.result.fitted, s),
                                    options.integrator);
    for (std::size_t k = 0; k < v.size(); ++k) sum += (v[k] - s.voltage_v[k]) * (v[k] - s.voltage_v[k]);
    c.held_out_rows += v.size();
  }
  c.held_out_rmse_v = c.held_out_rows ? std::sqrt(sum / double(c.held_out_rows)) : std::nan("");
  return c;
}

std::vector<Validation> validate_on(const std::vector<DataSet>& sets, const BatteryParams& start,
                                    const BatteryParams& fitted, const FitOptions& options) {
  std::vector<Validation> out;
  FitOptions soc_only = options;
  soc_only.free.clear();
  soc_only.progress = nullptr;
  for (const auto& s : sets) {
    Validation v;
    v.name = s.name;
    v.source = s.source;
    v.rows = s.time_s.size();
    v.initial_soc_fitted = !s.initial_soc.has_value();
    auto predict = [&](const BatteryParams& p, double& rmse, double& soc) {
      if (s.initial_soc) {
        soc = *s.initial_soc;
        rmse = rmse_v(simulate_voltage(p, s.time_s, s.current_a, initial_state(p, s), options.integrator), s.voltage_v);
        return;
      }
      const FitResult r = fit({s}, p, soc_only);
      soc = r.sets.front().initial_soc;
      rmse = r.sets.front().rmse_v;
    };
    predict(start, v.start_rmse_v, v.start_initial_soc);
    predict(fitted, v.fitted_rmse_v, v.fitted_initial_soc);
    out.push_back(std::move(v));
  }
  return out;
}

DataSet simulated_discharge(std::string name, const BatteryParams& truth, const std::function<double(double)>& current_a,
                            double dt_s, double cutoff_v, double max_s, double initial_soc, double voltage_noise_v,
                            double current_noise_a, unsigned seed) {
  const BatteryModel m(truth);
  std::vector<double> t{0.0}, i{0.0};
  BatteryState x = m.state_at_soc(initial_soc);
  for (int k = 1; k * dt_s <= max_s; ++k) {
    const double tk = k * dt_s;
    const double ik = current_a(tk);
    x = m.step(x, ik, dt_s);
    if (m.voltage_v(x) <= cutoff_v) break;
    t.push_back(tk);
    i.push_back(ik);
  }
  return synthetic_data_set(std::move(name), truth, t, i, initial_soc, voltage_noise_v, current_noise_a, seed);
}

}  // namespace hilstand::fit
