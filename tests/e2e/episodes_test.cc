// Loads that come and go, end to end: `hilstand run` on the
// simulated rig with the paper's 5 ohm experiment changed to 5 ohm from 200 to
// 400 s and then 10 ohm from 550 to 650 s (`until` on each parasitic step),
// checked in the database it wrote: two episodes, each R_p within 5 %, no
// estimate between them, and the predictor's load back to none in between.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <regex>

#include "e2e_fixture.h"

namespace hilstand::e2e {
namespace {

using ::testing::HasSubstr;

// paper-rp5.toml with absolute paths and the two loads.
std::string two_loads_experiment(const TempDir& dir) {
  std::string text = read_text(source("experiments/paper-rp5.toml"));
  text = std::regex_replace(text, std::regex("\"\\.\\./"), std::string("\"") + source(""));
  text = std::regex_replace(text, std::regex("name = \"paper-rp5\""), "name = \"two-loads\"");
  const std::string one_load = "[[parasitic]]\nat = { value = 200, unit = \"s\" }\nresistance = { value = 5, unit = \"ohm\" }\n";
  const std::size_t at = text.find(one_load);
  if (at == std::string::npos) throw std::runtime_error("paper-rp5.toml no longer has its [[parasitic]] table as expected");
  text.replace(at, one_load.size(),
               "[[parasitic]]\nat = { value = 200, unit = \"s\" }\nresistance = { value = 5, unit = \"ohm\" }\n"
               "until = { value = 400, unit = \"s\" }\n"
               "[[parasitic]]\nat = { value = 550, unit = \"s\" }\nresistance = { value = 10, unit = \"ohm\" }\n"
               "until = { value = 650, unit = \"s\" }\n");
  return dir.write("two-loads.toml", text);
}

struct Truth {
  double at_s, until_s, R_p_ohm;
};

TEST(Episodes, TwoLoadsThatComeAndGoAreTwoEpisodesInTheDatabase) {
  TempDir dir;
  const std::string db = dir.file("results.db");
  auto run = start_hilstand_run(dir, two_loads_experiment(dir), db, {"--quiet"});
  ASSERT_EQ(run->wait(300s), 0) << run->output();

  const auto all = runs(db);
  ASSERT_EQ(all.size(), 1u);
  const store::RunSummary& r = all[0];
  EXPECT_EQ(r.outcome, RunOutcome::kCompleted) << r.reason;
  EXPECT_EQ(r.sample_count, 8101);  // 8100, and the final sample after the stop

  // The two loads, each its own episode and estimate (RunSummary and the view).
  const std::vector<Truth> truth = {{200, 400, 5.0}, {550, 650, 10.0}};
  ASSERT_EQ(r.rp_episodes.size(), truth.size());
  for (std::size_t k = 0; k < truth.size(); ++k) {
    SCOPED_TRACE(::testing::Message() << "episode " << k + 1);
    const store::ParasiticEpisode& e = r.rp_episodes[k];
    EXPECT_EQ(e.episode, static_cast<int>(k + 1));
    EXPECT_GE(e.first_time_s, truth[k].at_s);
    EXPECT_LE(e.first_time_s, truth[k].at_s + 3.0);  // the start detected within 3 s
    EXPECT_GE(e.last_time_s, truth[k].until_s - 0.1);
    EXPECT_LE(e.last_time_s, truth[k].until_s + 3.0);  // and the end
    ASSERT_TRUE(e.R_p_ohm.has_value());
    EXPECT_NEAR(*e.R_p_ohm, truth[k].R_p_ohm, 0.05 * truth[k].R_p_ohm);
    RecordProperty("episode" + std::to_string(k + 1) + "_rp_ohm", std::to_string(*e.R_p_ohm));
  }
  ASSERT_TRUE(r.rp_estimate_ohm.has_value());
  EXPECT_NEAR(*r.rp_estimate_ohm, 10.0, 0.5);  // the latest episode's
  EXPECT_EQ(scalar_double(db, "SELECT rp_episode_count FROM run_summary"), 2.0);

  // No estimate between the loads or after them, and none formed from a
  // residual below the detector's threshold (the experiment's 0.5 A).
  EXPECT_EQ(scalar_double(db, "SELECT COUNT(*) FROM parasitic_estimates WHERE time_s > 404 AND time_s < 550"), 0.0);
  EXPECT_EQ(scalar_double(db, "SELECT COUNT(*) FROM parasitic_estimates WHERE time_s > 654"), 0.0);
  EXPECT_EQ(scalar_double(db, "SELECT COUNT(*) FROM parasitic_estimates WHERE R_p_ohm IS NOT NULL AND i_p_a <= 0.5"),
            0.0);
  EXPECT_EQ(scalar_double(db, "SELECT COUNT(*) FROM parasitic_estimates WHERE episode IS NULL"), 0.0);
  EXPECT_GT(scalar_double(db, "SELECT MIN(R_p_median_ohm) FROM parasitic_estimates WHERE episode = 2"), 9.0);

  // Each start and each end is a detection event naming the episode.
  EXPECT_EQ(scalar_double(db, "SELECT COUNT(*) FROM events WHERE kind = 'detection'"), 4.0);
  EXPECT_EQ(scalar_double(db, "SELECT COUNT(*) FROM events WHERE detail LIKE 'parasitic load detected (episode 2%'"), 1.0);
  EXPECT_EQ(scalar_double(db, "SELECT COUNT(*) FROM events WHERE detail LIKE 'parasitic load ended (episode 1%'"), 1.0);
  EXPECT_EQ(scalar_double(db, "SELECT COUNT(*) FROM events WHERE detail LIKE 'parasitic load ended (episode 2%'"), 1.0);

  // The predictor's load is back to none between the loads: 5 ohm for the
  // rest of the flight costs about 8 A x 400 s, 0.13 of a pack's charge, so
  // the predicted SOC at the end of the mission rises by about that much from
  // the last prediction with the load (390 s) to the first after its end
  // (420 s), instead of falling by the 30 s of flight between them.
  const auto soc_eom_at = [&](double t_s) {
    return scalar_double(db, "SELECT soc_eom_median FROM predictions WHERE time_s >= " + std::to_string(t_s - 0.05) +
                                 " ORDER BY time_s LIMIT 1");
  };
  EXPECT_GT(soc_eom_at(420) - soc_eom_at(390), 0.06)
      << "at 390 s " << soc_eom_at(390) << ", at 420 s " << soc_eom_at(420);
  // and down again when the 10 ohm comes (about 4 A x 250 s, 0.04).
  EXPECT_LT(soc_eom_at(570) - soc_eom_at(540), -0.02)
      << "at 540 s " << soc_eom_at(540) << ", at 570 s " << soc_eom_at(570);

  // `hilstand runs` and `show` say it too (run_summary's rp_episodes).
  const std::string episodes_text = std::get<std::string>(
      store::ResultsReader(db).query("SELECT rp_episodes FROM run_summary").rows.at(0).at(0));
  EXPECT_THAT(episodes_text, HasSubstr("; ")) << episodes_text;
}

}  // namespace
}  // namespace hilstand::e2e
