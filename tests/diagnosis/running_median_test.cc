#include "diagnosis/running_median.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

namespace hilstand {
namespace {

double brute_force_median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

TEST(RunningMedian, MatchesABruteForceMedianAfterEveryPush) {
  std::mt19937_64 rng(42);
  std::normal_distribution<double> normal(10.0, 3.0);
  std::uniform_int_distribution<int> small(0, 5);  // many duplicates
  std::exponential_distribution<double> skewed(0.5);
  for (int dist = 0; dist < 3; ++dist) {
    RunningMedian m;
    std::vector<double> all;
    for (int k = 0; k < 5000; ++k) {
      const double v = dist == 0 ? normal(rng) : dist == 1 ? small(rng) : skewed(rng);
      m.push(v);
      all.push_back(v);
      ASSERT_EQ(m.size(), all.size());
      if (k > 300 && k % 97 != 0) continue;  // every push early on, then a sample of them: sorting is slow
      ASSERT_DOUBLE_EQ(m.median(), brute_force_median(all)) << "distribution " << dist << " after " << k + 1;
    }
  }
}

TEST(RunningMedian, HandlesSortedInputAndInfinity) {
  RunningMedian up, down;
  for (int k = 1; k <= 1001; ++k) {
    up.push(k);
    down.push(1002 - k);
  }
  EXPECT_EQ(up.median(), 501);
  EXPECT_EQ(down.median(), 501);
  RunningMedian m;
  const double inf = std::numeric_limits<double>::infinity();
  m.push(5);
  m.push(inf);
  EXPECT_EQ(m.median(), inf);  // the mean of the middle two
  m.push(inf);
  EXPECT_EQ(m.median(), inf);
  m.push(1);
  m.push(2);
  EXPECT_EQ(m.median(), 5);
}

TEST(RunningMedian, EmptyIsNaNAndClearEmpties) {
  RunningMedian m;
  EXPECT_TRUE(std::isnan(m.median()));
  m.push(3);
  EXPECT_EQ(m.median(), 3);
  m.clear();
  EXPECT_TRUE(m.empty());
  EXPECT_TRUE(std::isnan(m.median()));
}

}  // namespace
}  // namespace hilstand
