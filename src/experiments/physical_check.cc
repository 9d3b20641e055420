// check_physical (reader.h): what an experiment asks of its packs and of the
// cycler, checked against the packs' own model before a stand is touched. A
// limit the packs at their initial state already violate would stop the run
// at its first reading with a message about the wiring; a limit no pack can
// reach never acts; a profile before 0 s or finer than the cycler's tick
// cannot be replayed as written.

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <string>

#include "common/table.h"
#include "experiments/reader.h"
#include "model/battery_model.h"

namespace hilstand::experiments::detail {
namespace {

// The cycler's tick: MacNet set points and waveform rows are timed in 10 ms
// steps (macnet::WaveformLimits::min_duration_s), so a profile step below it
// cannot be replayed.
constexpr double kCyclerTickS = 0.01;
// No pack is rated to carry more than this many times its capacity per hour
// (100 C): a current limit above it, for the smallest pack of the string, is
// not one the packs can reach, so it would never act.
constexpr double kMaxCRate = 100;
// A pack limit more than this factor above the highest full-charge voltage of
// the string's packs is not one they can reach: a reading that high (a sensor
// fault) would be believed.
constexpr double kMaxVoltageOverFull = 1.5;

struct PackVoltages {
  std::size_t index = 0;  // 0-based
  double at_start_v = 0;  // open-circuit voltage at the initial SOC
  double full_v = 0;      // open-circuit voltage at SOC 1
};

std::string pack_name(const Experiment& e, std::size_t k) {
  return fmt::format("pack {} ('{}')", k + 1, e.battery.packs[k].battery_path);
}

void check_voltage_limits(Reader& rd, const toml::table& safety, const Experiment& e) {
  TomlReader& r = rd.toml();
  const SafetyLimits& s = e.safety;
  std::vector<PackVoltages> packs;
  for (std::size_t k = 0; k < e.battery.packs.size(); ++k) {
    const BatteryParams& p = e.battery.packs[k].params;
    if (!(p.q_max_c > 0 && p.C_max_c > 0)) continue;  // not loaded: reported where it was read
    const BatteryModel model(p);
    const PackVoltages v{k, model.open_circuit_voltage_v(e.battery.initial_soc), model.open_circuit_voltage_v(1.0)};
    if (std::isfinite(v.at_start_v) && std::isfinite(v.full_v)) packs.push_back(v);
  }
  // Limits that contradict each other are reported where they were read; judged against the packs they say nothing.
  if (packs.empty() || (s.pack_min_voltage_v > 0 && s.pack_min_voltage_v >= s.pack_max_voltage_v)) return;
  auto highest = [&](auto field) {
    return *std::max_element(packs.begin(), packs.end(),
                             [&](const PackVoltages& a, const PackVoltages& b) { return a.*field < b.*field; });
  };
  auto lowest_start = *std::min_element(packs.begin(), packs.end(), [](const PackVoltages& a, const PackVoltages& b) {
    return a.at_start_v < b.at_start_v;
  });
  const PackVoltages top_start = highest(&PackVoltages::at_start_v);
  const PackVoltages top_full = highest(&PackVoltages::full_v);
  if (s.pack_max_voltage_v > 0) {
    if (s.pack_max_voltage_v <= top_start.at_start_v) {
      r.error(r.node(safety, "pack_max_voltage"),
              fmt::format("'pack_max_voltage' = {} V is at or below the open-circuit voltage of {} at the initial SOC "
                          "{} ({:.2f} V; {:.2f} V at full charge): its first reading would break the limit and stop "
                          "the run; set the limit above the pack's full-charge voltage, or check the battery file",
                          s.pack_max_voltage_v, pack_name(e, top_start.index), e.battery.initial_soc,
                          top_start.at_start_v, top_start.full_v));
    } else if (s.max_charge_current_a > 0 && s.pack_max_voltage_v < top_full.full_v) {
      r.error(r.node(safety, "pack_max_voltage"),
              fmt::format("'pack_max_voltage' = {} V is below the full-charge voltage of {} ({:.2f} V), and the run "
                          "may charge (max_charge_current = {} A): a charged pack would break the limit and stop the "
                          "run; set the limit above {:.2f} V, or set max_charge_current to 0",
                          s.pack_max_voltage_v, pack_name(e, top_full.index), top_full.full_v,
                          s.max_charge_current_a, top_full.full_v));
    } else if (s.pack_max_voltage_v > kMaxVoltageOverFull * top_full.full_v) {
      r.error(r.node(safety, "pack_max_voltage"),
              fmt::format("'pack_max_voltage' = {} V is not a physical limit for these packs: more than {}x the "
                          "full-charge voltage of {} ({:.2f} V), so a reading that high would be believed; give the "
                          "packs' rated maximum",
                          s.pack_max_voltage_v, kMaxVoltageOverFull, pack_name(e, top_full.index), top_full.full_v));
    }
  }
  if (s.pack_min_voltage_v > 0 && s.pack_min_voltage_v >= lowest_start.at_start_v) {
    r.error(r.node(safety, "pack_min_voltage"),
            fmt::format("'pack_min_voltage' = {} V is at or above the open-circuit voltage of {} at the initial SOC {} "
                        "({:.2f} V): the run would end at the cut-off at its first reading; lower the cut-off or start "
                        "from a higher initial_soc",
                        s.pack_min_voltage_v, pack_name(e, lowest_start.index), e.battery.initial_soc,
                        lowest_start.at_start_v));
  }
}

void check_current_limits(Reader& rd, const toml::table& safety, const Experiment& e) {
  TomlReader& r = rd.toml();
  std::optional<std::size_t> smallest;
  for (std::size_t k = 0; k < e.battery.packs.size(); ++k) {
    const double c = e.battery.packs[k].params.C_max_c;
    if (c > 0 && (!smallest || c < e.battery.packs[*smallest].params.C_max_c)) smallest = k;
  }
  if (!smallest) return;
  const double capacity_ah = e.battery.packs[*smallest].params.C_max_c / 3600.0;
  const double bound_a = kMaxCRate * capacity_ah;
  for (auto [key, value] : {std::pair{"max_discharge_current", e.safety.max_discharge_current_a},
                            std::pair{"max_charge_current", e.safety.max_charge_current_a}}) {
    if (!(value > bound_a)) continue;
    r.error(r.node(safety, key),
            fmt::format("'{}' = {} A is not a physical limit for these packs: {:.3g} C for {} (C_max {:.3g} Ah), and no "
                        "pack is rated above {} C ({:.0f} A), so the limit would never act; give the current the "
                        "packs are rated for",
                        key, value, value / capacity_ah, pack_name(e, *smallest), capacity_ah, kMaxCRate, bound_a));
  }
}

// The replayed profile's clock: the run starts at 0 s and the cycler steps in ticks.
void check_profile_clock(Reader& rd, const Experiment& e) {
  // A waveform's clock is its rows' durations, checked when it was read (model/mwf.h).
  if (!e.profile.waveform.empty()) return;
  const InputFile* stored = find_input(e.inputs, InputRole::kProfile, e.profile_path);
  if (!stored || e.profile.time_s.size() < 2) return;
  const NumericTable table = parse_numeric_table(stored->content, e.profile_path);
  const auto col = table.find_column("time_s");
  if (!col || table.rows.size() != e.profile.time_s.size()) return;
  const auto column = static_cast<std::int64_t>(*col + 1);
  const std::vector<double>& t = e.profile.time_s;
  if (t.front() < 0) {
    rd.extra().push_back({e.profile_path, table.row_lines.front(), column,
                          fmt::format("time_s = {} s: the replayed profile starts before 0 s, the start of the run; "
                                      "shift its times so the first is 0",
                                      t.front())});
  }
  std::size_t finest = 1;
  for (std::size_t i = 2; i < t.size(); ++i) {
    if (t[i] - t[i - 1] < t[finest] - t[finest - 1]) finest = i;
  }
  const double step_s = t[finest] - t[finest - 1];
  if (step_s < kCyclerTickS * (1 - 1e-9)) {
    rd.extra().push_back({e.profile_path, table.row_lines[finest], column,
                          fmt::format("time_s = {} s is {:.3g} s after the row before: the cycler steps every {} s, so "
                                      "a profile cannot change faster; resample it to {} s or coarser",
                                      t[finest], step_s, kCyclerTickS, kCyclerTickS)});
  }
}

}  // namespace

void check_physical(Reader& rd, const toml::table& root, const Experiment& e, bool profile_ok) {
  if (const toml::table* safety = root.get_as<toml::table>("safety")) {
    check_voltage_limits(rd, *safety, e);
    check_current_limits(rd, *safety, e);
  }
  if (profile_ok && !e.procedure) check_profile_clock(rd, e);
}

}  // namespace hilstand::experiments::detail
