#pragma once
// Recorded runs for the offline prognoser (hilstand prognose) and the
// simulated bench runs its tests and golden data are made from.
//
// A run file is CSV with the columns time_s, battery_current_a,
// motor_current_a, pack1_voltage_v, pack2_voltage_v (packN_voltage_v for as
// many packs as the string has, numbered from 1), in the logger's convention:
// voltages measured at time_s, currents what flowed over the interval ending
// there. The prognose output has one row per prediction time.

#include <cstdint>
#include <functional>
#include <ostream>
#include <string>
#include <vector>

#include "data/recording.h"
#include "diagnosis/noisy_run.h"
#include "model/battery_model.h"
#include "model/load_profile.h"
#include "prognosis/prognoser.h"

namespace hilstand {

struct RecordedSample {
  double time_s = 0;
  double battery_current_a = 0;
  double motor_current_a = 0;
  std::vector<double> pack_voltage_v;
};

struct RecordedRun {
  std::string path;
  std::vector<RecordedSample> samples;
  std::vector<std::int64_t> lines;  // file line of each sample, for messages
  std::vector<std::string> notes;   // what stood in for a quantity the file lacks
  std::size_t pack_count() const { return samples.empty() ? 0 : samples.front().pack_voltage_v.size(); }
};

// A run from recorded data of any format src/data reads (a run file as above,
// or a lab's export): the battery current (or power / voltage); the motor
// current, or the battery's where the file has one current only (then the
// diagnosis sees no parasitic load, as noted); pack1..N voltages, or the one
// voltage as one pack. Throws InputError naming the file.
RecordedRun recorded_run_from(data::Recording data);
// Reads and checks a file (data::read_recording, then recorded_run_from): at
// least one row, every value used finite, times strictly increasing. Throws
// InputError naming the file and line.
RecordedRun read_recorded_run(const std::string& path);
void write_recorded_run_csv(std::ostream& out, const RecordedRun& run);

// Runs the online prognoser over every sample; returns its predictions in order.
// `each`, when given, sees every sample's output (its index in run.samples);
// an exception it throws stops the run.
using PrognoserObserver = std::function<void(std::size_t sample, const PrognoserOutput& out)>;
std::vector<PrognosisReport> prognose_run(const RecordedRun& run, const std::vector<BatteryParams>& packs,
                                          const PowerDemand& demand, const PrognoserSettings& settings,
                                          const PrognoserObserver& each = {});

// The prognose output: time_s, soc_eom_min, soc_eom_median, soc_eom_max,
// eod_min_s, eod_median_s, eod_max_s, verdict (safe / uncertain / unsafe),
// probability (nan when not computed), detected (0/1), rp_ohm (inf when none).
void write_prognosis_csv(std::ostream& out, const std::vector<PrognosisReport>& reports);

// A simulated bench run: the current profile replayed on a string of packs
// (BatteryString: the cycler draws i_m, R_p across the string from
// switch_time_s draws V / R_p on top), with seeded white Gaussian noise on i*,
// i_m* and each pack's voltage (diagnosis/noisy_run.h), rewritten in the run
// file's logger convention. Ends when a pack's true voltage reaches cutoff_v,
// as the stand would stop.
struct BenchRunSettings {
  double R_p_ohm = 0;  // 0 or infinity: none
  double switch_time_s = 200;
  std::vector<ParasiticStep> steps;  // loads that come and go; when set, instead of R_p_ohm and switch_time_s
  double current_sigma_a = 0.05;
  double pack_voltage_sigma_v = 0.005;
  std::uint64_t seed = 1;
  double cutoff_v = 17.0;
};
RecordedRun simulate_bench_run(const LoadProfile& current_profile, const std::vector<BatteryParams>& packs,
                               const BenchRunSettings& settings);

}  // namespace hilstand
