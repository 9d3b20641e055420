#include "prognosis/recorded_run.h"

#include <fmt/format.h>

#include <cmath>
#include <string_view>

#include "common/error.h"
#include "common/table.h"
#include "diagnosis/noisy_run.h"

namespace hilstand {
namespace {

std::string pack_column(std::size_t k) { return fmt::format("pack{}_voltage_v", k + 1); }

}  // namespace

RecordedRun recorded_run_from(data::Recording data) {
  RecordedRun run;
  run.path = data.path;
  const std::vector<double> current = data::current_or_from_power(data);
  const std::vector<double>* motor = &data.motor_current_a;
  if (motor->empty()) {
    motor = &current;
    run.notes.push_back("no motor (cycler) current column: the battery's current stands for it, so the diagnosis "
                        "sees no parasitic load");
  }
  std::vector<const std::vector<double>*> packs;
  for (const auto& v : data.pack_voltage_v) packs.push_back(&v);
  if (packs.empty()) {
    if (data.voltage_v.empty()) {
      throw InputError(data.path, 0, "no pack voltage columns (pack1_voltage_v, ...) and no voltage column");
    }
    packs.push_back(&data.voltage_v);
    run.notes.push_back("no pack voltage columns: the one voltage is one pack's");
  }
  run.samples.reserve(data.size());
  for (std::size_t k = 0; k < data.size(); ++k) {
    RecordedSample s;
    s.time_s = data.time_s[k];
    s.battery_current_a = current[k];
    s.motor_current_a = (*motor)[k];
    for (const auto* v : packs) s.pack_voltage_v.push_back((*v)[k]);
    run.samples.push_back(std::move(s));
  }
  run.lines = std::move(data.lines);
  return run;
}

RecordedRun read_recorded_run(const std::string& path) { return recorded_run_from(data::read_recording(path)); }

void write_recorded_run_csv(std::ostream& out, const RecordedRun& run) {
  std::string header = "time_s,battery_current_a,motor_current_a";
  for (std::size_t k = 0; k < run.pack_count(); ++k) header += fmt::format(",{}", pack_column(k));
  out << header << '\n';
  // Fixed decimals well below the simulated noise (0.05 A, 5 mV): a modest file
  // that reads back to the same run for the prognoser's purposes.
  std::string line;
  for (const auto& s : run.samples) {
    line = fmt::format("{:.1f},{:.4f},{:.4f}", s.time_s, s.battery_current_a, s.motor_current_a);
    for (double v : s.pack_voltage_v) line += fmt::format(",{:.5f}", v);
    line += '\n';
    out << line;
  }
}

std::vector<PrognosisReport> prognose_run(const RecordedRun& run, const std::vector<BatteryParams>& packs,
                                          const PowerDemand& demand, const PrognoserSettings& settings,
                                          const PrognoserObserver& each) {
  if (run.pack_count() != packs.size()) {
    throw InputError(run.path, 0,
                     fmt::format("the run has {} pack voltage columns but {} packs were given", run.pack_count(),
                                 packs.size()));
  }
  PrognoserSettings s = settings;
  s.predict_inline = true;
  Prognoser prognoser(packs, demand, s);
  std::vector<PrognosisReport> reports;
  for (std::size_t k = 0; k < run.samples.size(); ++k) {
    const RecordedSample& sample = run.samples[k];
    const PrognoserOutput& out =
        prognoser.update({sample.time_s, sample.battery_current_a, sample.motor_current_a, sample.pack_voltage_v});
    if (each) each(k, out);
    if (out.prediction) reports.push_back(*out.prediction);
  }
  return reports;
}

void write_prognosis_csv(std::ostream& out, const std::vector<PrognosisReport>& reports) {
  out << "time_s,soc_eom_min,soc_eom_median,soc_eom_max,eod_min_s,eod_median_s,eod_max_s,verdict,probability,"
         "detected,rp_ohm\n";
  for (const auto& r : reports) {
    const Prediction& b = r.bounds;
    out << fmt::format("{:.10g},{:.10g},{:.10g},{:.10g},{:.10g},{:.10g},{:.10g},{},{:.10g},{},{:.10g}\n", r.time_s,
                       b.soc_at_end.min, b.soc_at_end.median, b.soc_at_end.max, b.end_time_s.min, b.end_time_s.median,
                       b.end_time_s.max, to_string(b.verdict), r.probability, r.detected ? 1 : 0, r.R_p_ohm);
  }
}

RecordedRun simulate_bench_run(const LoadProfile& current_profile, const std::vector<BatteryParams>& packs,
                               const BenchRunSettings& settings) {
  NoisyRunSettings n;
  n.R_p_ohm = settings.R_p_ohm;
  n.switch_time_s = settings.switch_time_s;
  n.steps = settings.steps;
  n.current_sigma_a = settings.current_sigma_a;
  n.pack_voltage_sigma_v = settings.pack_voltage_sigma_v;
  n.seed = settings.seed;
  n.cutoff_v = settings.cutoff_v;
  const std::vector<NoisyRunSample> sim = simulate_noisy_run(current_profile, packs, n);
  // simulate_noisy_run gives each sample the current that flows after it; a
  // logger records at t_k the current that flowed up to t_k: shift by one.
  RecordedRun run;
  run.path = "(simulated)";
  run.samples.reserve(sim.size());
  for (std::size_t k = 0; k < sim.size(); ++k) {
    RecordedSample s;
    s.time_s = sim[k].time_s;
    s.pack_voltage_v = sim[k].pack_voltage_v;
    if (k > 0) {
      s.battery_current_a = sim[k - 1].battery_current_a;
      s.motor_current_a = sim[k - 1].motor_current_a;
    }
    run.samples.push_back(std::move(s));
    run.lines.push_back(static_cast<std::int64_t>(k + 2));
  }
  return run;
}

}  // namespace hilstand
