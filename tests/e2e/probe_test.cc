// `hilstand probe` against a running simulator: every channel, numbered as an
// experiment counts it (from 1) and as MacNet does (from 0), both labelled.

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "e2e_fixture.h"

namespace hilstand::e2e {
namespace {

using ::testing::HasSubstr;
using ::testing::Not;

TEST(Probe, NamesEachChannelAsAnExperimentAndAsMacNetCountIt) {
  TempDir dir;
  SimStand stand(source("profiles/rigs/edge540-stand.toml"));  // two channels
  Child probe({binary("hilstand"), "probe", stand.cycler_uri()}, dir.file("probe.log"));
  ASSERT_EQ(probe.wait(std::chrono::seconds(30)), 0) << probe.output();
  const std::string out = probe.output();
  EXPECT_THAT(out, HasSubstr("SystemID HILSTAND-SIM-EDGE540"));
  EXPECT_THAT(out, HasSubstr("channel 1 (MacNet Chan 0): Stat"));
  EXPECT_THAT(out, HasSubstr("channel 2 (MacNet Chan 1): Stat"));
  EXPECT_THAT(out, Not(HasSubstr("channel 3")));
}

}  // namespace
}  // namespace hilstand::e2e
