#include "diagnosis/noisy_run.h"

#include <cmath>
#include <random>
#include <stdexcept>

#include "model/battery_string.h"

namespace hilstand {

std::vector<NoisyRunSample> simulate_noisy_run(const LoadProfile& profile, const std::vector<BatteryParams>& packs,
                                               const NoisyRunSettings& s) {
  if (profile.kind != LoadProfile::Kind::kCurrent) throw std::invalid_argument("simulate_noisy_run needs a current profile");
  BatteryString string(packs, s.soc0);
  std::mt19937_64 rng(s.seed);
  std::normal_distribution<double> unit(0.0, 1.0);
  std::vector<ParasiticStep> steps = s.steps;
  if (steps.empty() && s.R_p_ohm > 0 && std::isfinite(s.R_p_ohm)) steps.push_back({s.switch_time_s, BatteryString::kOpen, s.R_p_ohm});
  const auto R_p_at = [&](double t_s) {
    for (const ParasiticStep& p : steps) {
      if (t_s >= p.at_s && t_s < p.until_s && p.R_p_ohm > 0 && std::isfinite(p.R_p_ohm)) return p.R_p_ohm;
    }
    return BatteryString::kOpen;
  };
  std::vector<NoisyRunSample> run;
  run.reserve(profile.time_s.size());
  for (std::size_t k = 0; k < profile.time_s.size(); ++k) {
    const double t_s = profile.time_s[k];
    if (s.cutoff_v > 0 && string.min_pack_voltage_v() <= s.cutoff_v) break;
    const double R_p_ohm = R_p_at(t_s);
    const double i_m_a = profile.value[k];
    NoisyRunSample x;
    x.time_s = t_s;
    x.true_parasitic_current_a = string.parasitic_current_a(R_p_ohm);
    for (std::size_t p = 0; p < string.size(); ++p) {
      x.pack_voltage_v.push_back(string.pack_voltage_v(p) + s.pack_voltage_sigma_v * unit(rng));
      x.voltage_v += x.pack_voltage_v.back();
    }
    const double dt_s = k + 1 < profile.time_s.size() ? profile.time_s[k + 1] - t_s : 0.0;
    const double i_a = dt_s > 0 ? string.step(i_m_a, R_p_ohm, dt_s) : i_m_a + x.true_parasitic_current_a;
    x.battery_current_a = i_a + s.current_sigma_a * unit(rng);
    x.motor_current_a = i_m_a + s.current_sigma_a * unit(rng);
    run.push_back(std::move(x));
  }
  return run;
}

}  // namespace hilstand
