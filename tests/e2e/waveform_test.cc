// Waveform replay ([profile] mode = "waveform"): the profile handed to the
// cycler as a Maccor waveform and played on its clock, on the real hilstand
// and hilstand-sim processes. Compared with direct mode on the same
// experiment; refused before anything is sent when the cycler would refuse
// it; and on a hardware-style stand, the files where the tester reads them.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "e2e_fixture.h"

namespace hilstand::e2e {
namespace {

using ::testing::HasSubstr;

constexpr int kExitOk = 0;

// The paper's stand noise (profiles/rigs/edge540-stand.toml): 2 mV on each aux
// voltage; the current sensors' is of the same order in amperes x 0.01.
constexpr double kPackVoltageNoiseV = 0.002;

class Waveform : public ::testing::Test {
 protected:
  std::string experiment(const std::string& name, const std::string& mode, const std::string& stand,
                         const std::string& extra_stand = "", double duration_s = 60.0) {
    ExperimentSpec spec;
    spec.name = name;
    spec.stand = extra_stand + stand;  // keys first: a hardware stand ends with [[stand.relay]] tables
    spec.profile_path = first_seconds_of_flight(dir_, duration_s);
    spec.parasitic = {{duration_s / 3, 10.0}};
    spec.watchdog_s = 2.0;
    spec.profile_mode = mode;
    return dir_.write(name + ".toml", experiment_toml(spec));
  }
  std::string simulated_stand() { return "rig = \"" + rig_with_watchdog(dir_, 2.0) + "\"\nchannel = 1\n"; }
  int run(const std::string& file, const std::string& db, const std::string& log) {
    auto child = start_hilstand_run(dir_, file, db, {}, {}, log);
    const int status = child->wait(120s);
    output_ = child->output();
    return status;
  }
  std::vector<SampleRow> samples(const std::string& db) {
    std::vector<SampleRow> rows;
    store::ResultsReader(db).for_each_sample(1, [&](const SampleRow& s) { rows.push_back(s); });
    return rows;
  }

  TempDir dir_;
  std::string output_;
};

// The same experiment both ways: the waveform run's readings agree with the
// direct run's within the sensor noise, sample for sample, it sends no set
// point so the cycler refuses none, and the relay switches on the cycler's clock.
TEST_F(Waveform, AgreesWithDirectModeSampleForSampleAndHasNoThrottleRejections) {
  const std::string direct_db = dir_.file("direct.db"), wave_db = dir_.file("waveform.db");
  ASSERT_EQ(run(experiment("direct", "direct", simulated_stand()), direct_db, "direct.log"), kExitOk) << output_;
  ASSERT_EQ(run(experiment("waveform", "waveform", simulated_stand()), wave_db, "waveform.log"), kExitOk) << output_;

  const auto wave_runs = runs(wave_db);
  ASSERT_EQ(wave_runs.size(), 1u);
  EXPECT_EQ(wave_runs[0].outcome, RunOutcome::kCompleted) << wave_runs[0].reason;
  EXPECT_THAT(wave_runs[0].reason, HasSubstr("waveform played to its end"));
  EXPECT_EQ(scalar_double(wave_db, "SELECT COUNT(*) FROM events WHERE kind = 'throttle_rejection'"), 0.0);
  EXPECT_EQ(scalar_double(wave_db, "SELECT COUNT(*) FROM events WHERE kind = 'state_change' AND detail LIKE "
                                   "'running: waveform HS%played by the cycler on its own clock%'"),
            1.0);
  EXPECT_EQ(scalar_double(wave_db, "SELECT COUNT(*) FROM events WHERE kind = 'relay_switch' AND "
                                   "abs(time_s - 20.0) < 0.05"),
            1.0);

  const auto d = samples(direct_db), w = samples(wave_db);
  ASSERT_EQ(d.size(), 601u);  // 60 s at 10 Hz, then the stop's final sample (output off, relays open)
  ASSERT_EQ(w.size(), d.size());
  double worst_v = 0, worst_i = 0;
  for (std::size_t k = 0; k < d.size(); ++k) {
    ASSERT_NEAR(w[k].time_s, d[k].time_s, 1e-6) << "sample " << k;
    for (int p = 0; p < 2; ++p) worst_v = std::max(worst_v, std::abs(w[k].pack_voltage_v[p] - d[k].pack_voltage_v[p]));
    worst_i = std::max(worst_i, std::abs(w[k].battery_current_a - d[k].battery_current_a));
    EXPECT_NEAR(w[k].set_current_a, d[k].set_current_a, 1e-9) << "sample " << k;
    EXPECT_EQ(w[k].relay_closed, d[k].relay_closed) << "sample " << k;
  }
  EXPECT_LE(worst_v, 3 * kPackVoltageNoiseV);
  EXPECT_LE(worst_i, 0.05);
  // And the waveform run was not a direct one in disguise: the parasitic current showed
  // at its last tick, and was gone in the final sample after the stop.
  const auto& last_tick = w[w.size() - 2];
  EXPECT_GT(last_tick.battery_current_a - last_tick.cycler_current_a, 3.0);
  EXPECT_FALSE(w.back().relay_closed);
  EXPECT_NEAR(w.back().battery_current_a - w.back().cycler_current_a, 0.0, 0.1);
}

// A waveform the cycler would refuse (more rows than it takes) is refused by
// validate and by run, before any stand is opened or any run recorded.
TEST_F(Waveform, ACyclerThatWouldRefuseTheWaveformIsRefusedBeforeAnythingIsSent) {
  const std::string file = experiment("too-long", "waveform", simulated_stand(), "waveform_max_rows = 10\n");
  Child validate({binary("hilstand"), "validate", file}, dir_.file("validate.log"));
  EXPECT_NE(validate.wait(30s), kExitOk);
  EXPECT_THAT(validate.output(), HasSubstr("the cycler takes at most 10"));
  EXPECT_THAT(validate.output(), HasSubstr("mode = \"waveform\""));

  const std::string db = dir_.file("results.db");
  EXPECT_NE(run(file, db, "run.log"), kExitOk);
  EXPECT_THAT(output_, HasSubstr("the cycler takes at most 10"));
  EXPECT_FALSE(fs::exists(db) && !runs(db).empty());
}

// A hardware stand: MacNet cannot carry files, so they go to the tester's
// Maccor folder where it is mounted ([stand] waveform_dir), tab-separated
// with CRLF, and (6,2) starts the procedure from there.
TEST_F(Waveform, OnHardwareTheFilesGoToTheTestersMaccorFolderAndPlayFromThere) {
  const std::string maccor = dir_.file("maccor");
  fs::create_directories(maccor);
  SimProcess sim(binary("hilstand-sim"), {"--rig", rig_with_watchdog(dir_, 2.0), "--listen", "127.0.0.1:0",
                                          "--relay-listen", "127.0.0.1:0", "--maccor-dir", maccor});
  const std::string file = experiment("hardware", "waveform", hardware_stand(sim), "waveform_dir = \"maccor\"\n", 6.0);
  const std::string db = dir_.file("results.db");
  ASSERT_EQ(run(file, db, "run.log"), kExitOk) << output_;
  const auto all = runs(db);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kCompleted) << all[0].reason;

  std::vector<fs::path> mwf, procedures;
  for (const auto& f : fs::directory_iterator(fs::path(maccor) / "WAVEFORM")) mwf.push_back(f.path());
  for (const auto& f : fs::directory_iterator(fs::path(maccor) / "Procedur")) procedures.push_back(f.path());
  ASSERT_EQ(mwf.size(), 1u);
  ASSERT_EQ(procedures.size(), 1u);
  EXPECT_EQ(mwf[0].stem(), procedures[0].stem());
  EXPECT_LE(mwf[0].stem().string().size(), 24u);
  const std::string text = read_text(mwf[0].string());
  EXPECT_THAT(text.substr(0, text.find('\n') + 1), ::testing::MatchesRegex("R\tI\t0\t.*\r\n"));
  EXPECT_THAT(read_text(procedures[0].string()), HasSubstr("<StepType>FastWave</StepType>"));
}

// Without a mounted folder the files are written beside the experiment, and
// a tester without them refuses (6,2): the run fails saying where to copy them.
TEST_F(Waveform, WithoutTheFilesOnTheTesterTheRunSaysWhereToCopyThem) {
  SimProcess sim(binary("hilstand-sim"), {"--rig", rig_with_watchdog(dir_, 2.0), "--listen", "127.0.0.1:0",
                                          "--relay-listen", "127.0.0.1:0"});
  const std::string file = experiment("operator", "waveform", hardware_stand(sim), "", 6.0);
  const std::string db = dir_.file("results.db");
  EXPECT_NE(run(file, db, "run.log"), kExitOk);
  const auto all = runs(db);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kFailed);
  EXPECT_THAT(all[0].reason, HasSubstr("(6,2)"));
  EXPECT_THAT(all[0].reason, HasSubstr("C:\\Maccor\\WAVEFORM"));
  EXPECT_THAT(all[0].reason, HasSubstr("waveform_dir"));
  std::size_t written = 0;
  for (const auto& f : fs::directory_iterator(dir_.file("hilstand-waveforms"))) written += f.path().extension() == ".MWF";
  EXPECT_EQ(written, 1u);
}

}  // namespace
}  // namespace hilstand::e2e
