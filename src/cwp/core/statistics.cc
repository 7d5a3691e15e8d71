#include "cwp/core/statistics.h"

#include <boost/math/distributions/students_t.hpp>
#include <cmath>
#include <limits>

namespace cwp {

MeanSd ComputeMeanSd(const std::vector<double>& values) {
  MeanSd r;
  double sum = 0.0;
  for (double v : values)
    if (std::isfinite(v)) sum += v, ++r.n;
  if (r.n == 0) {
    r.mean = r.sd = std::numeric_limits<double>::quiet_NaN();
    return r;
  }
  r.mean = sum / r.n;
  double ss = 0.0;
  for (double v : values)
    if (std::isfinite(v)) ss += (v - r.mean) * (v - r.mean);
  r.sd = r.n > 1 ? std::sqrt(ss / (r.n - 1)) : 0.0;
  return r;
}

WelchTest ComputeWelchTest(const std::vector<double>& a, const std::vector<double>& b) {
  WelchTest w;
  const MeanSd x = ComputeMeanSd(a), y = ComputeMeanSd(b);
  if (x.n < 2 || y.n < 2) {
    w.t = w.dof = w.p = std::numeric_limits<double>::quiet_NaN();
    return w;
  }
  const double va = x.sd * x.sd / x.n, vb = y.sd * y.sd / y.n;
  if (va + vb == 0.0) {
    w.t = x.mean == y.mean
              ? 0.0
              : std::copysign(std::numeric_limits<double>::infinity(), x.mean - y.mean);
    w.dof = x.n + y.n - 2;
    w.p = x.mean == y.mean ? 1.0 : 0.0;
    return w;
  }
  w.t = (x.mean - y.mean) / std::sqrt(va + vb);
  w.dof = (va + vb) * (va + vb) / (va * va / (x.n - 1) + vb * vb / (y.n - 1));
  const boost::math::students_t dist(w.dof);
  w.p = 2.0 * boost::math::cdf(boost::math::complement(dist, std::abs(w.t)));
  return w;
}

}  // namespace cwp
