// libFuzzer target for experiment files: the input is the text of
// experiments/<name>.toml in a copy of tests/fuzz/fixtures, so the shipped
// seeds' "../profiles/..." paths find a battery file, a rig, a flight plan and a
// (trimmed) current profile. The input is also written there, so it can name
// itself or its neighbours.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>

#include "experiments/experiment.h"
#include "fuzz_support.h"

using namespace hilstand;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* bytes, std::size_t size) {
  static const fuzz::WorkDir dir("experiment");
  const std::string_view text(reinterpret_cast<const char*>(bytes), size);
  const std::string path = dir.write("experiments/fuzz-input.toml", text);
  fuzz::expect_only_input_errors([&] {
    const auto loaded = experiments::parse_experiment(path, text);
    fuzz::check(loaded.ok() == loaded.value.has_value());
    for (const auto& d : loaded.diagnostics) fuzz::check(!d.message.empty() && !d.format().empty());
    if (loaded.value) {
      const experiments::Experiment& e = *loaded.value;
      if (e.procedure) {
        // A procedure always ends: every step has a finite bound, every value is finite.
        fuzz::check(e.profile.time_s.empty() && !e.procedure->steps.empty());
        fuzz::check(std::isfinite(procedure_bound_s(*e.procedure)));
        for (const auto& st : e.procedure->steps) {
          fuzz::check(std::isfinite(step_bound_s(st)) && step_bound_s(st) > 0);
          fuzz::check(std::isfinite(st.current_a) && std::isfinite(st.power_w) && std::isfinite(st.high_a) &&
                      std::isfinite(st.low_a));
          for (const auto& c : st.until) fuzz::check(std::isfinite(c.value) && c.value > 0);
          for (std::size_t loop : st.loops) fuzz::check(loop < e.procedure->loops.size());
        }
      } else {
        fuzz::check(e.profile.time_s.size() >= 2 && e.profile.time_s.size() == e.profile.value.size());
      }
      for (std::size_t i = 1; i < e.parasitic.size(); ++i) fuzz::check(e.parasitic[i - 1].at_s <= e.parasitic[i].at_s);
      // Every number the run will use is finite: a unit conversion must not turn a large value into inf.
      for (const auto& p : e.parasitic) {
        fuzz::check(std::isfinite(p.at_s) && std::isfinite(p.resistance_ohm) && (!p.until_s || std::isfinite(*p.until_s)));
      }
      for (const auto& pack : e.battery.packs) fuzz::check(check_params(pack.params).empty());
      fuzz::check(std::isfinite(e.battery.initial_soc) && std::isfinite(e.safety.pack_min_voltage_v) &&
                  std::isfinite(e.safety.pack_max_voltage_v) && std::isfinite(e.safety.max_discharge_current_a) &&
                  std::isfinite(e.safety.max_charge_current_a) && e.safety.watchdog.count() >= 0 &&
                  e.prognoser.prediction_interval_s > 0);
      (void)records::to_json(experiments::run_record(e));  // what the store writes for the run
    }
  });
  return 0;
}
