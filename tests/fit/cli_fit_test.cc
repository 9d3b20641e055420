// hilstand fit as a user meets it: build/bin/hilstand run as a process on
// files in a temp dir and on a run `hilstand run` stored from the simulated
// stand; the battery file it writes, loaded back and checked.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>

#include "../report/real_campaign.h"
#include "support/temp_dir.h"
#include "common/error.h"
#include "data/recording.h"
#include "fit/fit.h"
#include "model/battery_file.h"
#include "simulated_runs.h"
#include "store/results_reader.h"
#include "store/sha256.h"

namespace hilstand::fit {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;
using hilstand::testing::hilstand_binary;
using hilstand::testing::run_command;

std::string source(const std::string& rel) { return std::string(HILSTAND_SOURCE_DIR) + "/" + rel; }

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

class FitCli : public ::testing::Test {
 protected:
  int fit_cmd(const std::string& args, std::string* out) {
    return run_command(fmt::format("'{}' fit {}", hilstand_binary(), args), out);
  }
  // A recorded file: `truth` simulated along a flight-like current, 5 mV noise.
  std::string recording(const std::string& name, const BatteryParams& truth, double duration_s, unsigned seed) {
    const auto t = testing::ten_hz_times(duration_s);
    const DataSet d = synthetic_data_set(name, truth, t, testing::flight_like_current_a(t), 1.0, 0.005, 0.02, seed);
    std::string text = "time_s,current_a,voltage_v\n";
    for (std::size_t k = 0; k < d.time_s.size(); ++k) {
      text += fmt::format("{},{},{}\n", d.time_s[k], d.current_a[k], d.voltage_v[k]);
    }
    const std::string path = dir_.file(name + ".csv");
    std::ofstream(path) << text;
    return path;
  }
  hilstand::testing::TempDir dir_;
};

TEST_F(FitCli, FitsRecordedFilesAndWritesABatteryFileWithItsProvenance) {
  BatteryParams truth = testing::edge_pack();
  truth.q_max_c *= 1.002;  // (more, and the open-circuit voltage would rise below some SOC)
  truth.R_s_ohm *= 0.9;
  const std::string a = recording("first", truth, 400, 1);
  const std::string b = recording("second", truth, 300, 2);
  const std::string out = dir_.file("fitted.toml");
  const std::string report = dir_.file("fit.html");
  std::string log;
  ASSERT_EQ(fit_cmd(fmt::format("--data '{}' '{}' --battery '{}' --initial-soc 1 -o '{}' --report '{}'", a, b,
                                source("profiles/batteries/edge540-pack.toml"), out, report),
                    &log),
            0)
      << log;
  EXPECT_THAT(log, HasSubstr("q_max"));
  EXPECT_THAT(log, HasSubstr("identifiable"));
  EXPECT_THAT(log, HasSubstr("RMSE"));
  EXPECT_THAT(log, HasSubstr("iteration"));

  // An ordinary battery file: load_battery_file reads it, every command can use it.
  const BatteryFile f = load_battery_file(out);
  EXPECT_NEAR(f.params.q_max_c / truth.q_max_c, 1.0, 0.005);
  EXPECT_NEAR(f.params.R_s_ohm / truth.R_s_ohm, 1.0, 0.03);
  ASSERT_TRUE(f.provenance.has_value());
  const Provenance& p = *f.provenance;
  EXPECT_EQ(p.tool, "hilstand fit");
  EXPECT_EQ(p.free, (std::vector<std::string>{"q_max", "R_s"}));
  ASSERT_EQ(p.sources.size(), 2u);
  // The hashes are the sources' own.
  EXPECT_EQ(p.sources[0].sha256, store::sha256_hex(slurp(a)));
  EXPECT_EQ(p.sources[1].sha256, store::sha256_hex(slurp(b)));
  EXPECT_EQ(p.sources[0].source, a);
  EXPECT_GT(p.iterations, 0);
  EXPECT_EQ(p.date_utc.size(), 20u);
  EXPECT_EQ(p.sources[0].initial_soc, 1.0);

  // The file reproduces the RMSE it states.
  double sum = 0;
  std::size_t rows = 0;
  for (std::size_t k = 0; k < 2; ++k) {
    data::Recording r = data::read_recording(k == 0 ? a : b);
    const auto v = simulate_voltage(f.params, r.time_s, r.current_a, BatteryModel(f.params).state_at_soc(1.0));
    const double e = rmse_v(v, r.voltage_v);
    EXPECT_NEAR(e, p.sources[k].rmse_v, 1e-9);
    sum += e * e * double(v.size());
    rows += v.size();
  }
  EXPECT_NEAR(std::sqrt(sum / double(rows)), p.rmse_v, 1e-9);
  EXPECT_LT(p.rmse_v, 0.006);

  // The report: self-contained, with both data sets and the parameter table.
  const std::string html = slurp(report);
  EXPECT_THAT(html, HasSubstr("uPlot"));
  EXPECT_THAT(html, HasSubstr("\"measured_v\""));
  EXPECT_THAT(html, HasSubstr("\"residual_v\""));
  EXPECT_THAT(html, HasSubstr("first"));
  EXPECT_THAT(html, HasSubstr("second"));
  // Nothing is fetched: no external script, style or image (the page's policy forbids it too).
  EXPECT_EQ(html.find("<script src"), std::string::npos);
  EXPECT_EQ(html.find("<link"), std::string::npos);
  EXPECT_THAT(html, HasSubstr("default-src 'none'"));
}

// --free all on one short discharge: what the data do not identify is held
// at the start's value and said so; --free-unidentifiable fits it anyway and
// flags it; --free auto is the first.
TEST_F(FitCli, HoldsWhatTheDataDoNotIdentifyUnlessAskedAndSaysSo) {
  const BatteryParams truth = testing::edge_pack();
  const std::string a = recording("short", truth, 300, 4);
  const std::string start = source("profiles/batteries/edge540-pack.toml");
  std::string log;
  const std::string held = dir_.file("held.toml");
  ASSERT_EQ(fit_cmd(fmt::format("--data '{}' --battery '{}' --initial-soc 1 --free all -o '{}' --quiet", a, start,
                                held),
                    &log),
            0)
      << log;
  EXPECT_THAT(log, HasSubstr("held: not identifiable from these data"));
  EXPECT_THAT(log, HasSubstr("R_self"));
  EXPECT_THAT(log, HasSubstr("sigma HAC"));
  EXPECT_THAT(log, HasSubstr("lower bound"));
  const BatteryFile f = load_battery_file(held);
  ASSERT_TRUE(f.provenance.has_value());
  EXPECT_LT(f.provenance->free.size(), kParamCount);
  EXPECT_GT(f.provenance->free.size(), 0u);
  for (const auto& name : f.provenance->free) EXPECT_NE(name, "R_self");
  EXPECT_EQ(f.params.R_self_ohm, truth.R_self_ohm);  // held at the start's value
  EXPECT_EQ(log.find(" no: "), std::string::npos) << log;  // what is left free is identified

  const std::string automatic = dir_.file("auto.toml");
  ASSERT_EQ(fit_cmd(fmt::format("--data '{}' --battery '{}' --initial-soc 1 --free auto -o '{}' --quiet", a, start,
                                automatic),
                    &log),
            0)
      << log;
  EXPECT_EQ(load_battery_file(automatic).provenance->free, f.provenance->free);

  const std::string all = dir_.file("all.toml");
  const int status = fit_cmd(fmt::format("--data '{}' --battery '{}' --initial-soc 1 --free all "
                                         "--free-unidentifiable -o '{}' --quiet",
                                         a, start, all),
                             &log);
  EXPECT_THAT(log, HasSubstr(" no: "));
  EXPECT_EQ(log.find("held:"), std::string::npos);
  if (status == 0) {
    EXPECT_EQ(load_battery_file(all).provenance->free.size(), kParamCount);
  } else {  // or refused as not physical, never written
    EXPECT_EQ(status, 2) << log;
    EXPECT_FALSE(fs::exists(all));
  }
  EXPECT_EQ(fit_cmd(fmt::format("--data '{}' --battery '{}' --free auto --free-unidentifiable -o '{}'", a, start,
                                dir_.file("x.toml")),
                    &log),
            2);
}

// --validate: the fitted model and the start run on files the fit never saw.
TEST_F(FitCli, ValidatePrintsTheHeldOutRmseOfTheFitAndOfTheStart) {
  BatteryParams truth = testing::edge_pack();
  truth.R_s_ohm *= 1.3;
  const std::string a = recording("seen", truth, 400, 5);
  const std::string b = recording("unseen", truth, 300, 6);
  std::string log;
  ASSERT_EQ(fit_cmd(fmt::format("--data '{}' --validate '{}' --battery '{}' --initial-soc 1 -o '{}' --quiet", a, b,
                                source("profiles/batteries/edge540-pack.toml"), dir_.file("v.toml")),
                    &log),
            0)
      << log;
  EXPECT_THAT(log, HasSubstr("held-out files"));
  const auto at = log.find("\nunseen ");
  ASSERT_NE(at, std::string::npos) << log;
  // "unseen  rows  START mV  FITTED mV ...": the fit predicts the unseen file better than the start.
  double start_mv = 0, fitted_mv = 0;
  std::size_t rows = 0;
  ASSERT_EQ(std::sscanf(log.c_str() + at, "\nunseen %zu %lf mV %lf mV", &rows, &start_mv, &fitted_mv), 3) << log;
  EXPECT_EQ(rows, 3001u);
  EXPECT_LT(fitted_mv, 0.7 * start_mv) << log;
  EXPECT_LT(fitted_mv, 7.0) << log;  // the noise is 5 mV
}

TEST_F(FitCli, RefusesToOverwriteWithoutForce) {
  const std::string a = recording("one", testing::edge_pack(), 200, 3);
  const std::string out = dir_.file("out.toml");
  std::ofstream(out) << "# mine\n";
  std::string log;
  const std::string args = fmt::format("--data '{}' --battery '{}' --initial-soc 1 -o '{}' --quiet", a,
                                       source("profiles/batteries/edge540-pack.toml"), out);
  EXPECT_EQ(fit_cmd(args, &log), 2) << log;
  EXPECT_THAT(log, HasSubstr(out));
  EXPECT_THAT(log, HasSubstr("--force"));
  EXPECT_EQ(slurp(out), "# mine\n");
  EXPECT_EQ(fit_cmd(args + " --force", &log), 0) << log;
  EXPECT_NO_THROW(load_battery_file(out));
}

TEST_F(FitCli, BadArgumentsAndMissingFilesExitWithTwoAndSayWhy) {
  const std::string cell = source("profiles/batteries/edge540-pack.toml");
  const std::string a = recording("one", testing::edge_pack(), 100, 4);
  const std::string out = dir_.file("out.toml");
  std::string log;
  EXPECT_EQ(fit_cmd(fmt::format("--battery '{}' -o '{}'", cell, out), &log), 2) << log;
  EXPECT_THAT(log, HasSubstr("--run"));
  EXPECT_EQ(fit_cmd(fmt::format("--run 1 --data '{}' --battery '{}' -o '{}'", a, cell, out), &log), 2) << log;
  EXPECT_EQ(fit_cmd(fmt::format("--data '{}' --battery '{}' -o '{}' --free q_max,R_x", a, cell, out), &log), 2);
  EXPECT_THAT(log, HasSubstr("R_x"));
  EXPECT_EQ(fit_cmd(fmt::format("--data '{}' --battery '{}' -o '{}'", dir_.file("missing.csv"), cell, out), &log), 2);
  EXPECT_THAT(log, HasSubstr("missing.csv"));
  EXPECT_EQ(fit_cmd(fmt::format("--data '{}' --battery '{}' -o '{}'", a, dir_.file("missing.toml"), out), &log), 2);
  EXPECT_EQ(fit_cmd(fmt::format("--data '{}' --battery '{}' -o '{}' --initial-soc 2", a, cell, out), &log), 2);
  const std::string bad = dir_.file("bad.csv");
  std::ofstream(bad) << "time_s,current_a\n0,1\n1,1\n";
  EXPECT_EQ(fit_cmd(fmt::format("--data '{}' --battery '{}' -o '{}'", bad, cell, out), &log), 2) << log;
  EXPECT_THAT(log, HasSubstr("bad.csv"));
  EXPECT_THAT(log, HasSubstr("voltage"));
  EXPECT_EQ(fit_cmd(fmt::format("--run 1 --db '{}' --battery '{}' -o '{}'", dir_.file("none.db"), cell, out), &log),
            2)
      << log;
  EXPECT_THAT(log, HasSubstr("none.db"));
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(FitCli, BatteryFileRejectsABadProvenance) {
  BatteryFile f;
  f.name = "x";
  f.params = testing::edge_pack();
  Provenance p;
  p.tool = "hilstand fit";
  p.hilstand_version = "0";
  p.date_utc = "2026-01-01T00:00:00Z";
  p.free = {"q_max"};
  p.solver = "s";
  p.termination = "CONVERGENCE";
  p.sources.push_back({"a", "a.csv", std::string(64, 'a'), 10, 0.01, std::nullopt});
  f.provenance = p;
  const std::string good = format_battery_file(f);
  const BatteryFile back = parse_battery_file("good.toml", good);
  EXPECT_EQ(back.params.q_max_c, f.params.q_max_c);  // bit for bit
  EXPECT_EQ(back.params.C_b3_f, f.params.C_b3_f);
  EXPECT_EQ(back.provenance->sources.at(0).sha256, std::string(64, 'a'));
  auto bad = [&](const std::string& from, const std::string& to) {
    std::string text = good;
    text.replace(text.find(from), from.size(), to);
    try {
      parse_battery_file("bad.toml", text);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  EXPECT_THAT(bad(std::string(64, 'a'), "abc"), HasSubstr("sha256"));
  EXPECT_THAT(bad("2026-01-01T00:00:00Z", "yesterday"), HasSubstr("date_utc"));
  EXPECT_THAT(bad("free = [\"q_max\"]", "free = [\"q_maxx\"]"), HasSubstr("free[0]"));
  EXPECT_THAT(bad("termination", "terminator"), HasSubstr("terminator"));
  EXPECT_THAT(bad("rows = 10", "rows = 0"), HasSubstr("rows"));
  EXPECT_THAT(bad("rows = 10", "rows = 10\ninitial_soc = 1.5"), HasSubstr("initial_soc"));
}

// The paper's per-pack case on the simulated rig: a run stored by `hilstand
// run`, each pack's true q_max and R_s (the experiment's per-pack values)
// recovered from it.
TEST_F(FitCli, RecoversEachPacksQmaxAndRsFromAStoredRun) {
  const auto run = hilstand::testing::run_real_campaign(fs::path(dir_.file("run")), 810, {std::nullopt});
  ASSERT_EQ(run.exit_status, 0) << run.log;
  const double true_q[] = {23685.96, 23591.40}, true_rs[] = {0.019, 0.021};
  for (int pack = 1; pack <= 2; ++pack) {
    const std::string out = dir_.file(fmt::format("pack{}.toml", pack));
    std::string log;
    ASSERT_EQ(fit_cmd(fmt::format("--run 1 --db '{}' --pack {} --battery '{}' -o '{}'", run.db_path, pack,
                                  source("profiles/batteries/edge540-pack.toml"), out),
                      &log),
              0)
        << log;
    const BatteryFile f = load_battery_file(out);
    EXPECT_NEAR(f.params.q_max_c / true_q[pack - 1], 1.0, 0.005) << log;
    EXPECT_NEAR(f.params.R_s_ohm / true_rs[pack - 1], 1.0, 0.03) << log;
    // The source's hash is that of the samples the fit read.
    store::ResultsReader reader(run.db_path);
    DataSet d;
    reader.for_each_sample(1, [&](const SampleRow& r) {
      const double v = r.pack_voltage_v[std::size_t(pack - 1)];
      if (!std::isfinite(v) || !std::isfinite(r.battery_current_a)) return;
      d.time_s.push_back(r.time_s);
      d.current_a.push_back(r.battery_current_a);
      d.voltage_v.push_back(v);
    });
    ASSERT_TRUE(f.provenance.has_value());
    EXPECT_EQ(f.provenance->sources.at(0).sha256, store::sha256_hex(series_text(d)));
    // The run is named by its UUID, which stays its name in any database.
    const std::string uuid = reader.run(1).uuid;
    ASSERT_FALSE(uuid.empty());
    EXPECT_THAT(f.provenance->sources.at(0).source, HasSubstr(fmt::format("run {} pack {}", uuid, pack)));
  }
  std::string log;
  EXPECT_EQ(fit_cmd(fmt::format("--run 1 --db '{}' --pack 3 --battery '{}' -o '{}'", run.db_path,
                                source("profiles/batteries/edge540-pack.toml"), dir_.file("p3.toml")),
                    &log),
            2);
  EXPECT_THAT(log, HasSubstr("2 packs"));
  EXPECT_EQ(fit_cmd(fmt::format("--run 7 --db '{}' --battery '{}' -o '{}'", run.db_path,
                                source("profiles/batteries/edge540-pack.toml"), dir_.file("p7.toml")),
                    &log),
            2);
  EXPECT_THAT(log, HasSubstr("7"));
}

}  // namespace
}  // namespace hilstand::fit
