// A lab's Maccor procedure run by the cycler itself with hilstand following
// it, end to end: `hilstand run` of the shipped experiments/
// characterize-procedure.toml on the simulated rig, the procedure delivered
// over MacNet and started with (6,2), checked in the database it wrote
// against the procedure's dry run on the same battery model; and the same run
// on a rig whose cycler ignores one end entry (an ignore_end fault), which the
// shadow of the procedure catches and stops the run for, safely.

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <regex>

#include "e2e_fixture.h"
#include "experiments/string_cell.h"
#include "maccor/execution.h"
#include "model/battery_file.h"

namespace hilstand::e2e {
namespace {

using ::testing::HasSubstr;

// The shipped experiment with absolute paths, on the Edge-540 stand (whose
// packs are the nominal file the dry run models) with `fault` appended to
// the rig file, from `soc0`.
std::string procedure_experiment(const TempDir& dir, const std::string& fault = "", double soc0 = 1.0) {
  // The rig's packs start where the experiment says they do.
  const std::string rig_text = std::regex_replace(shipped_rig_text("edge540-stand.toml"),
                                                  std::regex("initial_soc = 1.0"), fmt::format("initial_soc = {}", soc0));
  const std::string rig = dir.write("rig.toml", rig_text + fault);
  std::string text = read_text(source("experiments/characterize-procedure.toml"));
  text = std::regex_replace(text, std::regex("rig = \"[^\"]*\""), "rig = \"" + rig + "\"");
  text = std::regex_replace(text, std::regex("\"\\.\\./"), std::string("\"") + source(""));
  text = std::regex_replace(text, std::regex("procedure = \"characterize-string.000\""),
                            "procedure = \"" + source("experiments/characterize-string.000") + "\"");
  text = std::regex_replace(text, std::regex("initial_soc = 1.0"), fmt::format("initial_soc = {}", soc0));
  return dir.write("procedure.toml", text);
}

// The dry run of the shipped procedure on two nominal packs from `soc0`, as the experiment's reader makes it.
maccor::Execution dry_run(double soc0 = 1.0) {
  const maccor::ReadProcedure read = maccor::read_procedure(source("experiments/characterize-string.000"));
  if (!read.ok()) throw std::runtime_error(read.problems.front().format());
  const BatteryParams pack = load_battery_file(source("profiles/batteries/edge540-pack.toml")).params;
  experiments::StringCell cell(BatteryString({pack, pack}, soc0));
  maccor::ExecutionOptions options;
  options.capacity_ah = pack.C_max_c / 3600.0;
  return maccor::execute(*read.procedure, cell, options);
}

std::vector<std::vector<std::string>> rows_of(const store::QueryResult& q) {
  std::vector<std::vector<std::string>> out;
  for (const auto& row : q.rows) {
    std::vector<std::string> r;
    for (const auto& v : row) r.push_back(store::format_value(v));
    out.push_back(std::move(r));
  }
  return out;
}

TEST(MaccorProcedure, TheShippedProcedureRunsOnTheCyclerAsInItsDryRun) {
  TempDir dir;
  const std::string db = dir.file("results.db");
  auto run = start_hilstand_run(dir, procedure_experiment(dir), db, {"--quiet"});
  ASSERT_EQ(run->wait(300s), 0) << run->output();

  store::ResultsReader reader(db);
  const auto details = reader.show_run(1);
  ASSERT_TRUE(details);
  EXPECT_EQ(details->summary.outcome, RunOutcome::kCompleted) << details->summary.reason;
  EXPECT_EQ(details->end_kind, EndKind::kPlannedEnd) << details->summary.reason;
  EXPECT_THAT(details->summary.reason, HasSubstr("ran to its End on the cycler"));

  // Every step the dry run executed, in its order, ending where it ended: the
  // timed ends to the tick, the one voltage end within a second.
  const maccor::Execution dry = dry_run();
  ASSERT_TRUE(dry.reached_end);
  const auto steps = rows_of(details->steps);  // step_index, name, kind, started_s, ended_s, end_reason, charge
  ASSERT_EQ(steps.size(), dry.steps.size());
  for (std::size_t k = 0; k < steps.size(); ++k) {
    SCOPED_TRACE(::testing::Message() << "step row " << k + 1 << ": " << steps[k][1]);
    EXPECT_THAT(steps[k][1], ::testing::StartsWith(fmt::format("step {} ", dry.steps[k].step)));
    const double tolerance_s = dry.steps[k].ended_by.starts_with("voltage") ? 1.0 : 0.15;
    if (k + 1 < steps.size()) {  // the last ends with the run, a reading after the End
      EXPECT_NEAR(std::stod(steps[k][4]), dry.steps[k].end_s, tolerance_s);
    }
  }

  // The string's voltage in the run's samples against the dry run's records
  // at the same test time, away from the ticks where a step changes (where a
  // tick's offset is the whole current step).
  std::map<long, double> dry_v;  // by test time in ticks
  for (const maccor::RecordRow& r : dry.records) dry_v[std::lround(r.test_time_s * 10)] = r.voltage_v;
  std::vector<long> changes;
  for (const maccor::ExecutedStep& s : dry.steps) changes.push_back(std::lround(s.start_s * 10));
  double largest = 0, largest_at = 0;
  int compared = 0;
  reader.for_each_sample(1, [&](const SampleRow& s) {
    const long tick = std::lround(s.time_s * 10);
    const auto it = dry_v.find(tick);
    if (it == dry_v.end()) return;
    for (long c : changes) {
      if (std::abs(tick - c) <= 20) return;  // within 2 s of a step change
    }
    ++compared;
    if (const double d = std::abs(s.string_voltage_v - it->second); d > largest) largest = d, largest_at = s.time_s;
  });
  std::cout << fmt::format("[ figures  ] {} samples compared with the dry run's records: largest |V run - V dry| "
                           "{:.4f} V at {:.1f} s\n",
                           compared, largest, largest_at);
  EXPECT_GT(compared, 7000);
  EXPECT_LT(largest, 0.02);

  for (const auto& e : rows_of(details->events)) EXPECT_NE(e[1], "disagreement") << e[2];
}

// Procedure, run, fit, as README.md shows it: the shipped experiment as it is,
// on the lab stand whose packs are not the nominal file, and `hilstand fit`
// of each pack from the run finds the rig's own q_max and R_s.
TEST(MaccorProcedure, TheShippedProcedureCharacterizesTheLabStandsPacks) {
  TempDir dir;
  const std::string db = dir.file("lab.db");
  auto run = start_hilstand_run(dir, source("experiments/characterize-procedure.toml"), db, {"--quiet"});
  ASSERT_EQ(run->wait(300s), 0) << run->output();
  // profiles/rigs/lab-stand.toml's deviations from the nominal file, as characterization_test.cc has them.
  constexpr double kTrue[][2] = {{0.002, 0.15}, {-0.010, -0.12}};
  const BatteryParams nominal = load_battery_file(source("profiles/batteries/edge540-pack.toml")).params;
  for (int pack = 1; pack <= 2; ++pack) {
    SCOPED_TRACE(::testing::Message() << "pack " << pack);
    const std::string out = dir.file(fmt::format("B{}.toml", pack));
    Child fit({binary("hilstand"), "fit", "--run", "1", "--db", db, "--pack", std::to_string(pack), "--battery",
               source("profiles/batteries/edge540-pack.toml"), "-o", out},
              dir.file(fmt::format("fit{}.log", pack)));
    ASSERT_EQ(fit.wait(300s), 0) << fit.output();
    const BatteryParams fitted = load_battery_file(out).params;
    const double q = fitted.q_max_c / nominal.q_max_c - 1, r = fitted.R_s_ohm / nominal.R_s_ohm - 1;
    std::cout << fmt::format("[ figures  ] pack {}: q_max {:+.2f} % (rig {:+.2f} %), R_s {:+.1f} % (rig {:+.1f} %)\n",
                             pack, 100 * q, 100 * kTrue[pack - 1][0], 100 * r, 100 * kTrue[pack - 1][1]);
    EXPECT_NEAR(q, kTrue[pack - 1][0], 0.003);
    EXPECT_NEAR(r, kTrue[pack - 1][1], 0.02);
  }
}

// The parasitic schedule runs on the cycler's clock, as the samples do.
TEST(MaccorProcedure, TheParasiticLoadIsSwitchedOnTheCyclersClock) {
  TempDir dir;
  const std::string db = dir.file("results.db");
  std::string text = read_text(procedure_experiment(dir, "", 0.4));
  text += "\n[[parasitic]]\nat = { value = 100, unit = \"s\" }\nresistance = { value = 10, unit = \"ohm\" }\n"
          "until = { value = 200, unit = \"s\" }\n";
  auto run = start_hilstand_run(dir, dir.write("loaded.toml", text), db, {"--quiet"});
  ASSERT_EQ(run->wait(300s), 0) << run->output();

  store::ResultsReader reader(db);
  const auto details = reader.show_run(1);
  ASSERT_TRUE(details);
  EXPECT_EQ(details->end_kind, EndKind::kPlannedEnd) << details->summary.reason;
  std::vector<double> switched;
  for (const auto& e : rows_of(details->events)) {
    if (e[1] == "relay_switch") switched.push_back(std::stod(e[0]));
  }
  ASSERT_EQ(switched.size(), 2u);
  EXPECT_NEAR(switched[0], 100, 0.15);
  EXPECT_NEAR(switched[1], 200, 0.15);
  // The load's current, V / R, in the battery's and not the cycler's, while it is connected only.
  int loaded = 0, unloaded = 0;
  reader.for_each_sample(1, [&](const SampleRow& s) {
    const double residual = s.battery_current_a - s.cycler_current_a;
    if (s.time_s > 101 && s.time_s < 199) loaded += std::abs(residual - s.string_voltage_v / 10) < 0.3;
    if (s.time_s > 201 && s.time_s < 900) unloaded += std::abs(residual) > 0.3;
  });
  EXPECT_GT(loaded, 950);
  EXPECT_EQ(unloaded, 0);
}

TEST(MaccorProcedure, AnEndTheCyclerIgnoresIsADisagreementThatStopsTheRunSafely) {
  TempDir dir;
  const std::string db = dir.file("results.db");
  // Step 7, the C/2 discharge, never checks its first end entry (voltage <=
  // 36 V). From 40 % the discharge reaches it in about 20 minutes.
  const std::string fault = "\n[[fault]]\nkind = \"ignore_end\"\nstep = 7\nentry = 1\nat = { value = 0, unit = \"s\" }\n";
  constexpr double kSoc0 = 0.4;
  auto run = start_hilstand_run(dir, procedure_experiment(dir, fault, kSoc0), db, {"--quiet"});
  EXPECT_NE(run->wait(300s), 0) << run->output();

  store::ResultsReader reader(db);
  const auto details = reader.show_run(1);
  ASSERT_TRUE(details);
  EXPECT_EQ(details->summary.outcome, RunOutcome::kFailed);
  EXPECT_EQ(details->end_kind, EndKind::kCrossCheck) << details->summary.reason;
  EXPECT_THAT(details->summary.reason, HasSubstr("overran_end"));
  EXPECT_THAT(details->summary.reason, HasSubstr("step 7"));
  std::cout << "[ figures  ] " << details->summary.reason << "\n";

  bool disagreement = false, safe = false;
  double disagreement_at = 0;
  for (const auto& e : rows_of(details->events)) {
    if (e[1] == "disagreement") disagreement = true, disagreement_at = std::stod(e[0]);
    if (e[1] == "state_change" && e[2].starts_with("safe: output off, relays open")) safe = true;
  }
  EXPECT_TRUE(disagreement);
  EXPECT_TRUE(safe);
  // Caught after the end the cycler ignored (where the dry run's step 7
  // ends), once the voltage is past it by more than the sensors' tolerance
  // (20 mV) on two readings: at C/2 the string falls about 2 mV/s there.
  const maccor::Execution dry = dry_run(kSoc0);
  double ignored_end_s = 0;
  for (const maccor::ExecutedStep& s : dry.steps) {
    if (s.step == 7) ignored_end_s = s.end_s;
  }
  EXPECT_GT(disagreement_at, ignored_end_s);
  EXPECT_LT(disagreement_at, ignored_end_s + 30);
  std::cout << fmt::format("[ figures  ] the ignored end would have fired at {:.1f} s; the disagreement came at {:.1f} s\n",
                           ignored_end_s, disagreement_at);
}

}  // namespace
}  // namespace hilstand::e2e
