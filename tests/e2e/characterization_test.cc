// Bring your own packs, end to end, as src/fit/README.md ("Characterizing your packs")
// says to: the characterization campaign on the lab stand's simulated packs
// (which are not the nominal file), `hilstand fit` of each pack's q_max and
// R_s from the two stored runs, and the paper's four flights on those packs
// modelled once with the fitted files and once with the rig's true values:
// the same outcomes.

#include <fmt/format.h>
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <map>

#include "e2e_fixture.h"
#include "model/battery_file.h"

namespace hilstand::e2e {
namespace {

using ::testing::HasSubstr;

// The lab stand's packs, as profiles/rigs/lab-stand.toml makes them from the nominal file.
struct TruePack {
  double q_max_deviation, R_s_deviation;
};
constexpr TruePack kTrue[] = {{0.002, 0.15}, {-0.010, -0.12}};

std::string run_tool(const TempDir& dir, const std::vector<std::string>& args, const std::string& log) {
  std::vector<std::string> argv = {binary("hilstand")};
  argv.insert(argv.end(), args.begin(), args.end());
  Child c(argv, dir.file(log));
  const int status = c.wait(std::chrono::seconds(300));
  EXPECT_EQ(status, 0) << c.output();
  return c.output();
}

// The lab flight (experiments/lab-flight.toml) with its packs replaced by `packs`
// ([[battery.pack]] tables), and the campaign over it, written into `dir`.
std::string lab_flight_campaign(const TempDir& dir, const std::string& tag, const std::string& packs) {
  // The experiment's "../" paths made absolute (it is written elsewhere).
  std::string root = "\"";
  root.append(HILSTAND_SOURCE_DIR).append("/");
  std::string e = read_text(source("experiments/lab-flight.toml"));
  e = std::regex_replace(e, std::regex("\"\\.\\./"), root);
  const auto first = e.find("[[battery.pack]]");
  const auto end = e.find("[profile]");
  std::string pack_tables = packs;
  pack_tables.append("\n");
  e.replace(first, end - first, pack_tables);
  std::string experiment_name = tag;
  experiment_name.append("-flight.toml");
  dir.write(experiment_name, e);
  std::string c = read_text(source("experiments/lab-flight-campaign.toml"));
  const std::string base = "base = \"lab-flight.toml\"";
  std::string our_base = "base = \"";
  our_base.append(experiment_name).append("\"");
  c.replace(c.find(base), base.size(), our_base);
  std::string campaign_name = tag;
  campaign_name.append("-campaign.toml");
  return dir.write(campaign_name, c);
}

TEST(Characterization, TheFitFindsEachPackAndTheFlightsEndAsWithTheTrueValues) {
  TempDir dir;
  const std::string db = dir.file("lab.db");
  auto characterize = start_hilstand_run(dir, source("experiments/characterize-campaign.toml"), db, {"--quiet"}, {},
                                         "characterize.log");
  ASSERT_EQ(characterize->wait(std::chrono::seconds(900)), 0) << characterize->output();
  const auto stored = runs(db);
  ASSERT_EQ(stored.size(), 2u);
  for (const auto& r : stored) {
    EXPECT_EQ(r.outcome, RunOutcome::kCompleted) << r.reason;
    EXPECT_THAT(r.reason, HasSubstr("procedure done"));
  }

  const std::string nominal = source("profiles/batteries/edge540-pack.toml");
  const BatteryParams start = load_battery_file(nominal).params;
  std::string fitted_packs, true_packs;
  for (int pack = 1; pack <= 2; ++pack) {
    SCOPED_TRACE(pack);
    const std::string n = std::to_string(pack);
    const std::string out = dir.file(fmt::format("B{}.toml", n));
    run_tool(dir,
             {"fit", "--run", std::to_string(stored[0].id), "--run", std::to_string(stored[1].id), "--pack",
              std::to_string(pack), "--db", db, "--battery", nominal, "-o", out, "--quiet"},
             fmt::format("fit{}.log", n));
    const BatteryFile f = load_battery_file(out);
    const double q_true = start.q_max_c * (1 + kTrue[pack - 1].q_max_deviation);
    const double r_true = start.R_s_ohm * (1 + kTrue[pack - 1].R_s_deviation);
    EXPECT_NEAR(f.params.q_max_c, q_true, 0.005 * q_true);
    EXPECT_NEAR(f.params.R_s_ohm, r_true, 0.03 * r_true);
    RecordProperty(fmt::format("pack{}_q_max_error", n), fmt::format("{:.3g}", (f.params.q_max_c - q_true) / q_true));
    RecordProperty(fmt::format("pack{}_R_s_error", n), fmt::format("{:.3g}", (f.params.R_s_ohm - r_true) / r_true));
    // Everything else is the start's: the per-pack case frees q_max and R_s only.
    EXPECT_EQ(f.params.C_max_c, start.C_max_c);
    EXPECT_EQ(f.params.C_s_f, start.C_s_f);
    fitted_packs += fmt::format("[[battery.pack]]\nfile = \"{}\"\n", out);
    true_packs += fmt::format("[[battery.pack]]\nfile = \"{}\"\nq_max = {{ value = {:.6f}, unit = \"C\" }}\n"
                              "R_s = {{ value = {:.8f}, unit = \"ohm\" }}\n",
                              nominal, q_true, r_true);
  }

  const std::string fitted_db = dir.file("fitted.db"), true_db = dir.file("true.db");
  auto fitted = start_hilstand_run(dir, lab_flight_campaign(dir, "fitted", fitted_packs), fitted_db, {"--quiet"}, {},
                                   "fitted.log");
  ASSERT_EQ(fitted->wait(std::chrono::seconds(300)), 0) << fitted->output();
  auto truth = start_hilstand_run(dir, lab_flight_campaign(dir, "true", true_packs), true_db, {"--quiet"}, {},
                                  "true.log");
  ASSERT_EQ(truth->wait(std::chrono::seconds(300)), 0) << truth->output();
  const auto with_fit = runs(fitted_db), with_truth = runs(true_db);
  ASSERT_EQ(with_fit.size(), 4u);
  ASSERT_EQ(with_truth.size(), 4u);
  for (std::size_t k = 0; k < 4; ++k) {
    SCOPED_TRACE(with_truth[k].name);
    EXPECT_EQ(with_fit[k].outcome, with_truth[k].outcome);
    EXPECT_EQ(with_fit[k].cutoff_time_s.has_value(), with_truth[k].cutoff_time_s.has_value());
    // The prognoser's call: whether and (within a prediction or two) when it judged the flight unsafe.
    ASSERT_EQ(with_fit[k].first_unsafe_time_s.has_value(), with_truth[k].first_unsafe_time_s.has_value());
    if (with_truth[k].first_unsafe_time_s) {
      EXPECT_NEAR(*with_fit[k].first_unsafe_time_s, *with_truth[k].first_unsafe_time_s, 60.0);
    }
    ASSERT_EQ(with_fit[k].rp_estimate_ohm.has_value(), with_truth[k].rp_estimate_ohm.has_value());
    if (with_truth[k].rp_estimate_ohm) {
      EXPECT_NEAR(*with_fit[k].rp_estimate_ohm, *with_truth[k].rp_estimate_ohm, 0.02 * *with_truth[k].rp_estimate_ohm);
    }
    ASSERT_TRUE(with_fit[k].final_soc && with_truth[k].final_soc);
    EXPECT_NEAR(*with_fit[k].final_soc, *with_truth[k].final_soc, 0.01);
  }
}

}  // namespace
}  // namespace hilstand::e2e
