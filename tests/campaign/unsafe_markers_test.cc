// The unsafe-stand policy on its own (campaign/unsafe_markers.h): a run that
// ended unsafe_stop marks the stand it ran on; a campaign on a marked stand is
// refused until the marker is acknowledged, which removes it. Real files in a
// temporary state directory.

#include "campaign/unsafe_markers.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cstdlib>
#include <fstream>

#include "support/temp_dir.h"

namespace hilstand {
namespace {

using ::testing::ElementsAre;
using ::testing::HasSubstr;

experiments::Experiment on_rig(const std::string& name, const std::string& rig, int channel) {
  experiments::Experiment e;
  e.name = name;
  e.stand.kind = experiments::StandSpec::Kind::kSimulatedRig;
  e.stand.rig_path = rig;
  e.stand.channel = channel;
  return e;
}

experiments::Experiment on_cycler(const std::string& name, const std::string& uri, int channel) {
  experiments::Experiment e = on_rig(name, "", channel);
  e.stand.kind = experiments::StandSpec::Kind::kHardware;
  e.stand.cycler_uri = uri;
  return e;
}

CampaignRun ended(std::int64_t id, const std::string& name, RunOutcome outcome, int channel = 0) {
  CampaignRun run;
  run.run_id = id;
  run.name = name;
  run.channel = channel;
  run.result.outcome = outcome;
  run.result.reason = "relay 2 did not open: 10 ohm still across the string";
  return run;
}

class UnsafeMarkersTest : public ::testing::Test {
 protected:
  testing::TempDir dir_{"hilstand-unsafe-markers"};
  UnsafeMarkers markers_{dir_.path() / "state"};
};

TEST_F(UnsafeMarkersTest, AStandIsItsRigMadeAbsoluteOrItsCyclerAndItsChannel) {
  EXPECT_EQ(UnsafeMarkers::stand_key(on_cycler("a", "tcp://10.0.0.5:57570", 3)), "cycler tcp://10.0.0.5:57570 channel 3");
  const std::string rig = dir_.write("rig.toml", "");
  const std::string key = UnsafeMarkers::stand_key(on_rig("a", rig, 2));
  EXPECT_EQ(key, "rig " + rig + " channel 2");
  // The same rig named another way is the same stand.
  EXPECT_EQ(UnsafeMarkers::stand_key(on_rig("b", dir_.path().string() + "/./rig.toml", 2)), key);
  EXPECT_NE(UnsafeMarkers::stand_key(on_rig("a", rig, 1)), key);
}

TEST_F(UnsafeMarkersTest, AnUnsafeRunMarksTheChannelItRanOnAndTheNextCampaignThereIsRefused) {
  experiments::Campaign campaign;
  campaign.experiments = {on_cycler("flight", "tcp://10.0.0.5:57570", 1)};
  campaign.channels = {1, 2};  // run on channels 1 and 2: the run says which
  EXPECT_FALSE(mark_if_unsafe(markers_, campaign, ended(7, "flight", RunOutcome::kCompleted, 2), "r.db"));
  const auto marked = mark_if_unsafe(markers_, campaign, ended(8, "flight", RunOutcome::kUnsafeStop, 2), "r.db");
  ASSERT_TRUE(marked);
  EXPECT_TRUE(marked->written);
  EXPECT_EQ(marked->key, "cycler tcp://10.0.0.5:57570 channel 2");
  const auto text = markers_.find(marked->key);
  ASSERT_TRUE(text);
  EXPECT_THAT(*text, HasSubstr("stand: cycler tcp://10.0.0.5:57570 channel 2\nrun 8 (flight) in "));
  EXPECT_THAT(*text, HasSubstr("r.db: relay 2 did not open"));

  // Channel 1 is not marked; channel 2 is, and refused until acknowledged.
  EXPECT_TRUE(check_unsafe_stands(markers_, {on_cycler("next", "tcp://10.0.0.5:57570", 1)}, false).refused.empty());
  const std::vector<experiments::Experiment> next{on_cycler("next", "tcp://10.0.0.5:57570", 2)};
  const UnsafeStands refused = check_unsafe_stands(markers_, next, false);
  ASSERT_EQ(refused.refused.size(), 1u);
  EXPECT_EQ(refused.refused[0].key, marked->key);
  EXPECT_EQ(refused.refused[0].marker, *text);
  EXPECT_EQ(refused.refused[0].file, markers_.path(marked->key));
  EXPECT_TRUE(refused.acknowledged.empty());
  EXPECT_TRUE(markers_.find(marked->key)) << "refusing leaves the marker";

  const UnsafeStands acknowledged = check_unsafe_stands(markers_, next, true);
  EXPECT_TRUE(acknowledged.refused.empty());
  EXPECT_THAT(acknowledged.acknowledged, ElementsAre(marked->key));
  EXPECT_FALSE(markers_.find(marked->key)) << "acknowledging removes the marker";
  EXPECT_TRUE(check_unsafe_stands(markers_, next, false).refused.empty());
}

TEST_F(UnsafeMarkersTest, ARunWhoseExperimentIsNotInTheCampaignMarksNothing) {
  experiments::Campaign campaign;
  campaign.experiments = {on_cycler("flight", "tcp://10.0.0.5:57570", 1)};
  EXPECT_FALSE(mark_if_unsafe(markers_, campaign, ended(3, "other", RunOutcome::kUnsafeStop), "r.db"));
  EXPECT_FALSE(std::filesystem::exists(dir_.path() / "state"));
}

TEST_F(UnsafeMarkersTest, AMarkerThatCannotBeWrittenIsReportedNotLost) {
  const std::string blocked = dir_.write("state-is-a-file", "");
  const UnsafeMarkers markers{blocked};  // a file where the directory should be
  experiments::Campaign campaign;
  campaign.experiments = {on_cycler("flight", "tcp://10.0.0.5:57570", 1)};
  const auto marked = mark_if_unsafe(markers, campaign, ended(4, "flight", RunOutcome::kUnsafeStop), "r.db");
  ASSERT_TRUE(marked);
  EXPECT_FALSE(marked->written);
}

TEST(StateDir, TheEnvironmentDecidesWhereTheMarkersAre) {
  const char* saved = std::getenv("HILSTAND_STATE_DIR");
  const std::string keep = saved ? saved : "";
  ::setenv("HILSTAND_STATE_DIR", "/srv/lab/state", 1);
  EXPECT_EQ(state_dir(), std::filesystem::path("/srv/lab/state"));
  ::unsetenv("HILSTAND_STATE_DIR");
  ::setenv("XDG_STATE_HOME", "/home/lab/.state", 1);
  EXPECT_EQ(state_dir(), std::filesystem::path("/home/lab/.state/hilstand"));
  ::unsetenv("XDG_STATE_HOME");
  if (saved) ::setenv("HILSTAND_STATE_DIR", keep.c_str(), 1);
}

}  // namespace
}  // namespace hilstand
