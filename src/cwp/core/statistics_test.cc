#include "cwp/core/statistics.h"

#include <gtest/gtest.h>

#include <cmath>

namespace cwp {
namespace {

TEST(Statistics, MeanAndSampleStandardDeviation) {
  const MeanSd s = ComputeMeanSd({2, 4, 4, 4, 5, 5, 7, 9, NAN});
  EXPECT_EQ(s.n, 8);
  EXPECT_DOUBLE_EQ(s.mean, 5.0);
  EXPECT_NEAR(s.sd, std::sqrt(32.0 / 7.0), 1e-14);
  EXPECT_EQ(ComputeMeanSd({3.0}).sd, 0.0);
  EXPECT_TRUE(std::isnan(ComputeMeanSd({}).mean));
}

// Welch's example (Wikipedia, "Welch's t-test", example 1 of two samples of 15):
// t = -2.46, dof = 24.99, p = 0.021.
TEST(Statistics, WelchTestMatchesThePublishedExample) {
  const std::vector<double> a = {27.5, 21.0, 19.0, 23.6, 17.0, 17.9, 16.9, 20.1,
                                 21.9, 22.6, 23.1, 19.6, 19.0, 21.7, 21.4};
  const std::vector<double> b = {27.1, 22.0, 20.8, 23.4, 23.4, 23.5, 25.8, 22.0,
                                 24.8, 20.2, 21.9, 22.1, 22.9, 20.5, 24.4};
  const WelchTest w = ComputeWelchTest(a, b);
  EXPECT_NEAR(w.t, -2.46, 0.005);
  EXPECT_NEAR(w.dof, 24.99, 0.01);
  EXPECT_NEAR(w.p, 0.021, 0.0005);
  // Symmetric in the order of the samples, up to the sign of t.
  const WelchTest r = ComputeWelchTest(b, a);
  EXPECT_DOUBLE_EQ(r.t, -w.t);
  EXPECT_DOUBLE_EQ(r.p, w.p);
}

TEST(Statistics, WelchTestWithoutVarianceOrData) {
  EXPECT_EQ(ComputeWelchTest({1, 1, 1}, {1, 1}).p, 1.0);
  EXPECT_EQ(ComputeWelchTest({1, 1, 1}, {0, 0}).p, 0.0);
  EXPECT_TRUE(std::isnan(ComputeWelchTest({1}, {0, 2}).p));
}

}  // namespace
}  // namespace cwp
