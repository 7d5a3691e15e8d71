#pragma once
// Summary statistics across seeds and the significance test of the comparison
// tables (docs/baselines.md).
#include <vector>

namespace cwp {

struct MeanSd {
  double mean = 0.0;
  double sd = 0.0;  ///< sample standard deviation (n - 1); 0 for one value
  int n = 0;
};
/// NaN values are skipped; n = 0 gives NaN mean and sd.
MeanSd ComputeMeanSd(const std::vector<double>& values);

/// Welch's two-sample t-test (unequal variances), two-sided.
struct WelchTest {
  double t = 0.0;    ///< (mean a - mean b) / sqrt(s_a^2 / n_a + s_b^2 / n_b)
  double dof = 0.0;  ///< Welch-Satterthwaite degrees of freedom
  double p = 1.0;    ///< two-sided p-value; NaN when undefined (see below)
};
/// Needs at least 2 finite values per sample. When both variances are 0 the test
/// is undefined: p = 1 if the means are equal, else 0 (every seed on one side).
WelchTest ComputeWelchTest(const std::vector<double>& a, const std::vector<double>& b);

}  // namespace cwp
