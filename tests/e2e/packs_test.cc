// A string of four packs, end to end: `hilstand run` on a simulated rig whose
// channel has four packs in series (tests/e2e/data/four-pack-stand.toml), and
// every pack's voltage, each pack's estimate and the export in the database it
// wrote.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <regex>

#include "e2e_fixture.h"

namespace hilstand::e2e {
namespace {

// `"path"`, built by append: `"\"" + std::string` trips g++ 12's -Wrestrict at -O3.
std::string quoted(const std::string& path) {
  std::string q("\"");
  q.append(path).append("\"");
  return q;
}

// paper-nominal.toml on the four-pack rig, B3 and B4 added, for the first 60 s of the flight.
std::string four_pack_experiment(const TempDir& dir) {
  std::string text = read_text(source("experiments/paper-nominal.toml"));
  text = std::regex_replace(text, std::regex("\"\\.\\./"), std::string("\"") + source(""));
  text = std::regex_replace(text, std::regex("name = \"paper-nominal\""), "name = \"four-packs\"");
  text = std::regex_replace(text, std::regex("\"[^\"]*profiles/rigs/edge540-stand.toml\""),
                            quoted(source("tests/e2e/data/four-pack-stand.toml")));
  text = std::regex_replace(text, std::regex("\"[^\"]*profiles/currents/edge540-sample-b12.csv\""),
                            quoted(first_seconds_of_flight(dir, 60)));
  text = std::regex_replace(text, std::regex("pack_serials = \\[\"B1\", \"B2\"\\]"),
                            "pack_serials = [\"B1\", \"B2\", \"B3\", \"B4\"]");
  const std::size_t at = text.find("[profile]");
  if (at == std::string::npos) throw std::runtime_error("paper-nominal.toml no longer has a [profile] table");
  text.insert(at, "[[battery.pack]]\nfile = \"" + source("profiles/batteries/edge540-pack.toml") +
                      "\"\n[[battery.pack]]\nfile = \"" + source("profiles/batteries/edge540-pack.toml") + "\"\n");
  return dir.write("four-packs.toml", text);
}

TEST(Packs, AFourPackStringRunsToTheEndWithEveryPacksVoltageStored) {
  TempDir dir;
  const std::string db = dir.file("results.db");
  auto run = start_hilstand_run(dir, four_pack_experiment(dir), db, {"--quiet"});
  ASSERT_EQ(run->wait(300s), 0) << run->output();

  const auto all = runs(db);
  ASSERT_EQ(all.size(), 1u);
  EXPECT_EQ(all[0].outcome, RunOutcome::kCompleted) << all[0].reason;
  const double samples = scalar_double(db, "SELECT COUNT(*) FROM samples");
  EXPECT_GE(samples, 600.0);
  // Every sample has the four packs' voltages, near a full Edge-540T pack's, and nothing beyond B4.
  for (int k = 1; k <= 4; ++k) {
    SCOPED_TRACE(::testing::Message() << "pack " << k);
    const std::string v = "pack" + std::to_string(k) + "_voltage_v";
    EXPECT_EQ(scalar_double(db, "SELECT COUNT(*) FROM samples WHERE " + v + " BETWEEN 18 AND 21.25"), samples);
  }
  EXPECT_EQ(scalar_double(db, "SELECT COUNT(*) FROM samples WHERE pack5_voltage_v IS NOT NULL "
                              "OR pack8_voltage_v IS NOT NULL"),
            0.0);
  // The cycler's string voltage is the four packs' sum (to the rig's noise), so it is 4 packs, not 2.
  EXPECT_LT(scalar_double(db, "SELECT MAX(ABS(string_voltage_v - pack1_voltage_v - pack2_voltage_v - "
                              "pack3_voltage_v - pack4_voltage_v)) FROM samples"),
            0.05);
  EXPECT_EQ(scalar_double(db, "SELECT COUNT(DISTINCT pack) FROM sample_pack_voltages"), 4.0);
  // The prognoser was fed all four: one estimate per pack per sample.
  EXPECT_EQ(scalar_double(db, "SELECT COUNT(DISTINCT pack) FROM live_estimates"), 4.0);
  const double pack1_estimates = scalar_double(db, "SELECT COUNT(*) FROM live_estimates WHERE pack = 1");
  EXPECT_GE(pack1_estimates, samples - 1);
  EXPECT_EQ(scalar_double(db, "SELECT COUNT(*) FROM live_estimates WHERE pack = 4"), pack1_estimates);
  // And `hilstand export` gives the four columns.
  const auto exported = store::ResultsReader(db).export_table(all[0].id, store::ExportTable::kSamples);
  EXPECT_THAT(exported.columns, ::testing::Contains("pack4_voltage_v"));
  EXPECT_THAT(exported.columns, ::testing::Not(::testing::Contains("pack5_voltage_v")));
}

}  // namespace
}  // namespace hilstand::e2e
