// The simulated cycler executes a Maccor procedure of steps, as a tester does
// (SimChannel::start_procedure, maccor/execution.h): its readings carry the
// procedure's step, cycle and times, the test ends at the End step with RF2
// 193, and the run through MacNet agrees with the dry run of the same
// procedure on the same pack (hilstand simulate --procedure).

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "maccor/execution.h"
#include "maccor/procedure_file.h"
#include "maccor/shadow.h"
#include "model/battery_file.h"
#include "sim/sim_channel.h"
#include "sim_fixture.h"

namespace hilstand::simtest {
namespace {

namespace stat = macnet::stat;
namespace rf2 = macnet::rf2;

std::string read_text(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

const std::string kCharacterize = source_path("experiments/characterize-pack.000");

BatteryParams pack() { return load_battery_file(source_path("profiles/batteries/edge540-pack.toml")).params; }

std::shared_ptr<const maccor::ProcedureFile> procedure(const std::string& path) {
  maccor::ReadProcedure r = maccor::read_procedure(path);
  if (!r.ok()) throw std::runtime_error(r.problems.front().format());
  return std::make_shared<const maccor::ProcedureFile>(std::move(*r.procedure));
}

// The dry run's cell: the battery model, as `hilstand simulate --procedure` has it.
class ModelCell : public maccor::Cell {
 public:
  explicit ModelCell(const BatteryParams& p) : model_(p), x_(model_.full_state()) {}
  double voltage() const override { return model_.voltage_v(x_); }
  double voltage_after(double i, double dt) const override { return model_.voltage_v(model_.step(x_, i, dt)); }
  void advance(double i, double dt) override { x_ = model_.step(x_, i, dt); }
  double soc() const override { return model_.soc(x_); }

 private:
  BatteryModel model_;
  BatteryState x_;
};

// The dry run at test time t: its step, and its voltage between the records
// either side (linear, within a step; a step's first reading is its start's).
struct DryAt {
  int step = 0;
  double voltage_v = 0;
};
DryAt dry_at(const maccor::Execution& dry, double t) {
  const auto& rows = dry.records;
  auto it = std::upper_bound(rows.begin(), rows.end(), t + 1e-9,
                             [](double x, const maccor::RecordRow& r) { return x < r.test_time_s; });
  const maccor::RecordRow& before = it == rows.begin() ? rows.front() : *std::prev(it);
  if (it == rows.end() || it->step != before.step || it->test_time_s <= before.test_time_s) {
    return {before.step, before.voltage_v};
  }
  const double f = (t - before.test_time_s) / (it->test_time_s - before.test_time_s);
  return {before.step, before.voltage_v + f * (it->voltage_v - before.voltage_v)};
}

TEST(ProcedurePlay, AChannelRunsEveryStepOfAProcedureOnItsOwnClockToItsEnd) {
  sim::ChannelConfig c;
  c.packs = {{"", pack(), 0}};
  sim::SimChannel ch(c, {}, 1, /*watchdog_s=*/0.5);  // a direct-mode test would be suspended in 0.5 s
  const auto proc = procedure(kCharacterize);
  ASSERT_EQ(ch.start_procedure(proc, "characterize", 0.0), macnet::procedure_result::kOk);
  EXPECT_EQ(ch.start_procedure(proc, "again", 0.0), macnet::procedure_result::kNotAvailable);
  EXPECT_EQ(ch.readings().step, 1);
  std::set<int> steps_seen;
  int highest_cycle = 0;
  double t = 0;
  for (; ch.stat() == stat::kActive && t < 8 * 3600.0; t += sim::SimChannel::kTickS) {
    ch.step(sim::SimChannel::kTickS, t + sim::SimChannel::kTickS, BatteryString::kOpen);
    steps_seen.insert(ch.readings().step);
    highest_cycle = std::max(highest_cycle, ch.readings().cycle);
  }
  EXPECT_EQ(ch.stat(), stat::kCompleted);
  EXPECT_EQ(ch.readings().rf2, rf2::kNormalEnd);
  EXPECT_EQ(ch.load_current_a(), 0.0);
  // Every step that takes time ran: settle, discharge, rest, charge, rest, pulse, rest, relax.
  for (int s : {1, 2, 3, 4, 5, 7, 8, 10}) EXPECT_TRUE(steps_seen.count(s)) << "step " << s;
  const maccor::Execution* run = ch.procedure_execution();
  ASSERT_NE(run, nullptr);
  EXPECT_TRUE(run->reached_end);
  // The dry run of the same procedure on the same pack, at the channel's tick.
  ModelCell cell(pack());
  maccor::ExecutionOptions o;
  o.dt_s = sim::SimChannel::kTickS;
  o.capacity_ah = pack().C_max_c / 3600.0;
  const maccor::Execution dry = maccor::execute(*proc, cell, o);
  ASSERT_EQ(run->steps.size(), dry.steps.size());
  for (std::size_t k = 0; k < dry.steps.size(); ++k) {
    EXPECT_EQ(run->steps[k].step, dry.steps[k].step);
    EXPECT_NEAR(run->steps[k].end_s, dry.steps[k].end_s, 0.05) << "executed step " << k;
  }
  ch.reset();
  EXPECT_FALSE(ch.running_procedure());
}

// Through MacNet, as `hilstand run` will deliver it: uploaded into the
// simulated tester's folder, started with (6,2), followed with (4,7) in
// virtual time; the voltage agrees with the dry run's records.
TEST(ProcedurePlay, ThroughMacNetTheRunAgreesWithTheDryRunOfTheSameProcedure) {
  const std::string battery = source_path("profiles/batteries/edge540-pack.toml");
  auto sim = start_sim(write_rig("procedure.toml", "[rig]\nseed = 3\n[[channel]]\ninitial_soc = 1.0\n"
                                                   "[[channel.pack]]\nbattery = \"" +
                                                       battery + "\"\n"),
                       {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  const std::string text = read_text(kCharacterize);
  auto up = s->call("hilstand.sim", {{"Upload", {{"Kind", "procedure"}, {"Name", "CHARPACK"}, {"Text", text}}}});
  ASSERT_TRUE(up.ok()) << up.message;
  auto started = s->macnet(6, 2, 0, {{"TestName", "characterize"}, {"ProcName", "CHARPACK"}});
  ASSERT_TRUE(started.ok()) << started.message;
  ASSERT_EQ(started.value["Result"], 0) << started.value.dump();

  // The dry runs: at the CLI's time step (0.1 s) and at the channel's tick (0.01 s).
  auto dry_run = [&](double dt_s) {
    ModelCell cell(pack());
    maccor::ExecutionOptions o;
    o.dt_s = dt_s;
    o.capacity_ah = pack().C_max_c / 3600.0;
    return maccor::execute(*procedure(kCharacterize), cell, o);
  };
  const maccor::Execution dry_cli = dry_run(0.1), dry_tick = dry_run(sim::SimChannel::kTickS);
  struct Difference {
    double largest_v = 0, at_s = 0;
    double largest_same_step_v = 0;  // where both are in the same step
    int other_step = 0;              // samples where they are not
  } cli, tick;
  auto compare = [](const maccor::Execution& dry, const macnet::ChannelReadings& r, Difference& d) {
    const DryAt rec = dry_at(dry, r.test_time_s);
    const double dv = std::abs(r.voltage_v - rec.voltage_v);
    if (dv > d.largest_v) {
      d.largest_v = dv;
      d.at_s = r.test_time_s;
    }
    if (rec.step == r.step) {
      d.largest_same_step_v = std::max(d.largest_same_step_v, dv);
    } else {
      ++d.other_step;
    }
  };
  int samples = 0;
  for (int k = 0; k < 30000; ++k) {
    s.advance(10.0);
    auto r = s->channel_readings(0);
    ASSERT_TRUE(r.ok()) << r.message;
    if (r.value.stat != stat::kActive) {
      EXPECT_EQ(r.value.stat, stat::kCompleted);
      EXPECT_EQ(r.value.rf2, rf2::kNormalEnd);
      break;
    }
    compare(dry_cli, r.value, cli);
    compare(dry_tick, r.value, tick);
    ++samples;
  }
  EXPECT_GT(samples, 2000);
  for (const auto& [name, d] : {std::pair{"0.1 s", cli}, std::pair{"0.01 s", tick}}) {
    std::printf("through MacNet against the dry run at %s: %d samples every 10 s; largest voltage difference %.4f V "
                "(at %.0f s), %.4f V where both are in the same step; %d samples in another step\n",
                name, samples, d.largest_v, d.at_s, d.largest_same_step_v, d.other_step);
  }
  RecordProperty("largest_voltage_difference_v", std::to_string(tick.largest_v));
  // The same steps at the same times, on the same model; the voltages differ
  // by what a line between the dry run's records (every 1 s or 10 s) misses of
  // a step's first seconds.
  EXPECT_EQ(tick.other_step, 0);
  EXPECT_EQ(cli.other_step, 0);
  EXPECT_LT(tick.largest_v, 0.05);
  EXPECT_LT(cli.largest_v, 0.05);
}

// A simulated cycler made to ignore one end entry (the C/2 discharge's
// "voltage <= 17.2 V"), watched by the procedure's shadow on its readings at
// 10 Hz: the step that went on past its end is the disagreement found, and the
// safety end that then ends it is consistent with the procedure.
TEST(ProcedurePlay, AChannelThatIgnoresAnEndEntryIsCaughtByTheShadow) {
  sim::ChannelConfig c;
  c.packs = {{"", pack(), 0}};
  sim::SimChannel ch(c, {}, 1, 0);
  ch.ignore_end(2, 0);
  const auto proc = procedure(kCharacterize);
  ASSERT_EQ(ch.start_procedure(proc, "characterize", 0.0), macnet::procedure_result::kOk);
  maccor::ShadowOptions so;
  so.capacity_ah = pack().C_max_c / 3600.0;
  maccor::ProcedureShadow shadow(*proc, so);
  std::vector<maccor::Disagreement> found;
  double t = 0;
  for (int tick = 1; ch.stat() == stat::kActive && t < 8 * 3600.0; ++tick) {
    t += sim::SimChannel::kTickS;
    ch.step(sim::SimChannel::kTickS, t, BatteryString::kOpen);
    if (tick % 10 != 0) continue;  // the controller polls at 10 Hz
    const auto& r = ch.readings();
    for (auto& d : shadow.observe({r.test_time_s, r.step_time_s, r.step, r.voltage_v, -r.current_a, r.capacity_ah})) {
      found.push_back(std::move(d));
    }
  }
  ASSERT_EQ(found.size(), 1u) << found.back().message;
  EXPECT_EQ(found[0].kind, maccor::DisagreementKind::kOverranEnd);
  EXPECT_EQ(found[0].step, 2);
  std::printf("%s: %s\n", std::string(to_string(found[0].kind)).c_str(), found[0].message.c_str());
  // The channel went on to its safety end, 17 V, and from there to the End.
  EXPECT_EQ(ch.readings().rf2, rf2::kNormalEnd);
  EXPECT_EQ(ch.procedure_execution()->steps[1].ended_by, "voltage <= 17 V (channel safety)");
}

TEST(ProcedurePlay, AProcedureTheSimulatorCannotRunIsRefusedAtUploadSayingWhy) {
  auto sim = start_sim(write_rig("procedure-refused.toml", one_channel_rig(1.0, 0.0)), {"--virtual-time"});
  Session s(sim->addresses().cycler.at(0));
  const std::string formula =
      "<MaccorTestProcedure><ProcSteps><TestStep><StepType>Chg Func</StepType><StepMode>Current</StepMode>"
      "<StepValue>0|CRATE</StepValue><Ends><EndEntry><EndType>Voltage</EndType><SpecialType></SpecialType>"
      "<Oper>&gt;=</Oper><Step>002</Step><Value>42</Value></EndEntry></Ends></TestStep>"
      "<TestStep><StepType>End</StepType><StepMode></StepMode><StepValue></StepValue></TestStep>"
      "</ProcSteps></MaccorTestProcedure>";
  auto up = s->call("hilstand.sim", {{"Upload", {{"Kind", "procedure"}, {"Name", "FORMULA"}, {"Text", formula}}}});
  ASSERT_FALSE(up.ok());
  EXPECT_NE(up.message.find("cannot be executed by this simulator: step 1 (Chg Func)"), std::string::npos) << up.message;
  auto broken = s->call("hilstand.sim", {{"Upload", {{"Kind", "procedure"}, {"Name", "BROKEN"}, {"Text", "<Maccor"}}}});
  ASSERT_FALSE(broken.ok());
  EXPECT_NE(broken.message.find("procedure BROKEN refused"), std::string::npos) << broken.message;
  // Refused, it is not in the folder: starting it is "no such procedure" (Result 3).
  auto started = s->macnet(6, 2, 0, {{"TestName", "x"}, {"ProcName", "FORMULA"}});
  EXPECT_FALSE(started.ok());
  EXPECT_NE(started.message.find("Result 3"), std::string::npos) << started.message;
}

}  // namespace
}  // namespace hilstand::simtest
