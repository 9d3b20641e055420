// A public Maccor waveform as a profile ([profile] current = "X.mwf"): the
// US06 drive cycle from TRI-AMDD/beep (../shared/data/real/waveforms) replayed
// on a simulated 18650 cell by the real hilstand and hilstand-sim processes,
// once in direct mode (its rows as current set points, the file's 3 W
// discharge limit converted along the modelled cell) and once handed to the
// cycler as the file's own rows, played on its clock. The two runs' samples
// are compared one by one; the largest differences are printed.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <vector>

#include "common/input_file.h"
#include "e2e_fixture.h"
#include "model/battery_file.h"
#include "model/mwf_profile.h"

namespace hilstand::e2e {
namespace {

using ::testing::HasSubstr;

const std::string kUs06 =
    std::string(HILSTAND_SOURCE_DIR) + "/../shared/data/real/waveforms/beep-US06_reference_custom_settings.mwf";
constexpr double kInitialSoc = 0.8;   // room for the file's charge rows below their 4.2 V end
constexpr double kAuxVoltageNoiseV = 0.002;
constexpr double kAuxCurrentNoiseA = 0.01;

class MwfProfile : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!fs::exists(kUs06)) GTEST_SKIP() << "the public data is not here: " << kUs06;
    const std::string cell = source("profiles/batteries/nasa-18650-cell.toml");
    rig_ = dir_.write("cell-rig.toml",
                      "[rig]\nname = \"one 18650 cell (simulated)\"\nseed = 6\nsystem_id = \"HILSTAND-SIM-CELL\"\n"
                      "physics_step = { value = 0.1, unit = \"s\" }\nwatchdog = { value = 2, unit = \"s\" }\n"
                      "[noise]\ncurrent = { value = 5, unit = \"mA\" }\nvoltage = { value = 1, unit = \"mV\" }\n"
                      "aux_voltage = { value = 2, unit = \"mV\" }\naux_current = { value = 10, unit = \"mA\" }\n"
                      "[[channel]]\ninitial_soc = " + std::to_string(kInitialSoc) + "\n"
                      "  [[channel.pack]]\n  battery = \"" + cell + "\"\n  min_voltage = { value = 2.9, unit = \"V\" }\n"
                      "  [[channel.relay]]\n  relay = 1\n  resistance = { value = 10, unit = \"ohm\" }\n");
    // The prognoser predicts against the current the direct run replays.
    const WaveformProfile w =
        load_waveform_profile(kUs06, read_file_bytes(kUs06), {load_battery_file(cell).params}, kInitialSoc);
    std::string csv = "time_s,current_a\n";
    for (std::size_t k = 0; k < w.profile.time_s.size(); ++k) {
      csv += std::to_string(w.profile.time_s[k]) + "," + std::to_string(w.profile.value[k]) + "\n";
    }
    demand_ = dir_.write("us06-demand.csv", csv);
    cell_ = cell;
  }
  std::string experiment(const std::string& mode) {
    return dir_.write(
        "us06-" + mode + ".toml",
        "[experiment]\nname = \"us06-" + mode + "\"\nseed = 11\n[stand]\nrig = \"" + rig_ + "\"\nchannel = 1\n"
        "[battery]\ninitial_soc = " + std::to_string(kInitialSoc) + "\n[[battery.pack]]\nfile = \"" + cell_ + "\"\n"
        "[profile]\ncurrent = \"" + kUs06 + "\"\nmode = \"" + mode + "\"\n"
        "[flight_plan]\nrecorded = \"" + demand_ + "\"\n"
        "[safety]\npack_min_voltage = { value = 3.0, unit = \"V\" }\npack_max_voltage = { value = 4.25, unit = \"V\" }\n"
        "max_discharge_current = { value = 2, unit = \"A\" }\nmax_charge_current = { value = 1, unit = \"A\" }\n"
        "watchdog = { value = 2, unit = \"s\" }\n"
        "[prognoser]\nprediction_interval = { value = 60, unit = \"s\" }\nload_bound_fraction = 0.3\n"
        "detection_threshold = { value = 0.5, unit = \"A\" }\n");
  }
  int run(const std::string& file, const std::string& db, const std::string& log) {
    auto child = start_hilstand_run(dir_, file, db, {}, {}, log);
    const int status = child->wait(300s);
    output_ = child->output();
    return status;
  }
  std::vector<SampleRow> samples(const std::string& db) {
    std::vector<SampleRow> rows;
    store::ResultsReader(db).for_each_sample(1, [&](const SampleRow& s) { rows.push_back(s); });
    return rows;
  }

  TempDir dir_;
  std::string rig_, demand_, cell_, output_;
};

TEST_F(MwfProfile, TheUs06WaveformRunsDirectAndAsAWaveformWithTheSameSamples) {
  const std::string direct_db = dir_.file("direct.db"), wave_db = dir_.file("waveform.db");
  ASSERT_EQ(run(experiment("direct"), direct_db, "direct.log"), 0) << output_;
  ASSERT_EQ(run(experiment("waveform"), wave_db, "waveform.log"), 0) << output_;
  for (const auto& db : {direct_db, wave_db}) {
    const auto r = runs(db);
    ASSERT_EQ(r.size(), 1u);
    EXPECT_EQ(r[0].outcome, RunOutcome::kCompleted) << r[0].reason;
  }
  EXPECT_THAT(runs(wave_db)[0].reason, HasSubstr("waveform played to its end (600.0 s"));
  // Each run says what became of the file's rows.
  EXPECT_EQ(scalar_double(direct_db, "SELECT COUNT(*) FROM events WHERE kind = 'info' AND detail LIKE "
                                     "'profile %: 560 rows, 600.0 s, replayed in direct mode%converted to current "
                                     "along the modelled string%'"),
            1.0);
  EXPECT_EQ(scalar_double(wave_db, "SELECT COUNT(*) FROM events WHERE kind = 'info' AND detail LIKE "
                                   "'profile %: its 560 rows played by the cycler as written'"),
            1.0);
  EXPECT_EQ(scalar_double(wave_db, "SELECT COUNT(*) FROM events WHERE kind = 'throttle_rejection'"), 0.0);

  const auto d = samples(direct_db), w = samples(wave_db);
  ASSERT_EQ(d.size(), 6001u);  // 600 s at 10 Hz, and the sample after the output went off
  ASSERT_EQ(w.size(), d.size());
  double worst_v = 0, worst_i = 0, worst_cycler_i = 0, peak_a = 0;
  std::size_t at_v = 0, at_i = 0;
  for (std::size_t k = 0; k < d.size(); ++k) {
    ASSERT_NEAR(w[k].time_s, d[k].time_s, 1e-6) << "sample " << k;
    EXPECT_NEAR(w[k].set_current_a, d[k].set_current_a, 1e-9) << "sample " << k;
    const double dv = std::abs(w[k].pack_voltage_v[0] - d[k].pack_voltage_v[0]);
    const double di = std::abs(w[k].battery_current_a - d[k].battery_current_a);
    if (dv > worst_v) worst_v = dv, at_v = k;
    if (di > worst_i) worst_i = di, at_i = k;
    worst_cycler_i = std::max(worst_cycler_i, std::abs(w[k].cycler_current_a - d[k].cycler_current_a));
    peak_a = std::max(peak_a, w[k].battery_current_a);
  }
  std::printf("US06 direct vs waveform, %zu samples: largest difference %.4f V (pack voltage, at %.1f s), %.4f A "
              "(battery current, at %.1f s), %.4f A (cycler current); peak discharge %.3f A\n",
              d.size(), worst_v, d[at_v].time_s, worst_i, d[at_i].time_s, worst_cycler_i, peak_a);
  EXPECT_LE(worst_v, 4 * kAuxVoltageNoiseV);
  EXPECT_LE(worst_i, 6 * kAuxCurrentNoiseA);
  // The 3 W limit held the 1 A peaks on the cycler too.
  EXPECT_LT(peak_a, 0.95);
  EXPECT_GT(peak_a, 0.6);
}

}  // namespace
}  // namespace hilstand::e2e
