#include "cwp/report/run_evidence.h"

#include <algorithm>
#include <cmath>

namespace cwp {
using json = nlohmann::json;

std::vector<LatentRun> LatentRuns(const json& evaluation) {
  std::vector<LatentRun> out;
  for (const auto& r : evaluation.at("runs")) {
    const json& tr = r.at("trajectory");
    if (!tr.contains("feature")) continue;
    LatentRun run;
    run.set = r.at("start_set").get<std::string>();
    const json &t = tr.at("t"), &f = tr.at("feature"), &p = tr.at("p"), &v = tr.at("v_cmd");
    for (size_t k = 0; k < f.size(); ++k) {
      if (f[k].empty()) continue;
      const std::vector<double> e = f[k].get<std::vector<double>>();
      run.t.push_back(t[k].get<double>());
      run.e.push_back(
          Eigen::Map<const Eigen::VectorXd>(e.data(), static_cast<Eigen::Index>(e.size())));
      run.p.emplace_back(p[k][0].get<double>(), p[k][1].get<double>(), p[k][2].get<double>());
      run.v.emplace_back(v[k][0].get<double>(), v[k][1].get<double>(), v[k][2].get<double>());
    }
    if (!run.t.empty()) out.push_back(std::move(run));
  }
  return out;
}

json ClosedLoopDecrease::ToJson() const {
  auto frac = [](int a, int b) { return b > 0 ? json(static_cast<double>(a) / b) : json(nullptr); };
  return {{"runs", runs},
          {"pairs", pairs},
          {"decreasing_fraction", frac(decreasing, pairs)},
          {"decreasing_at_certified_rate_fraction", frac(at_rate, pairs)},
          {"monotone_runs_fraction", frac(monotone_runs, runs)},
          {"median_final_over_initial_V", std::isfinite(median_final_over_initial_v)
                                              ? json(median_final_over_initial_v)
                                              : json(nullptr)}};
}

ClosedLoopDecrease MeasureDecrease(const std::vector<LatentRun>& runs, const Eigen::MatrixXd& P,
                                   double eta, double floor, double spacing_s,
                                   const std::string& set) {
  ClosedLoopDecrease d;
  std::vector<double> ratios;
  for (const auto& r : runs) {
    if (!set.empty() && r.set != set) continue;
    if (r.t.size() < 2) continue;
    ++d.runs;
    bool monotone = true;
    size_t j = 0;
    for (size_t k = 0; k < r.t.size(); ++k) {
      // The first sample at least spacing_s after t_k.
      j = std::max(j, k + 1);
      while (j < r.t.size() && r.t[j] - r.t[k] < spacing_s - 1e-9) ++j;
      if (j >= r.t.size()) break;
      if (r.e[k].norm() <= floor) continue;
      const double v0 = QuadraticV(P, r.e[k]), v1 = QuadraticV(P, r.e[j]);
      const double dt = r.t[j] - r.t[k];
      ++d.pairs;
      if (v1 < v0)
        ++d.decreasing;
      else
        monotone = false;
      if ((v1 - v0) / dt <= -eta * r.e[k].squaredNorm()) ++d.at_rate;
    }
    if (monotone) ++d.monotone_runs;
    const double v_first = QuadraticV(P, r.e.front());
    if (v_first > 0) ratios.push_back(QuadraticV(P, r.e.back()) / v_first);
  }
  if (ratios.empty()) {
    d.median_final_over_initial_v = NAN;
  } else {
    std::sort(ratios.begin(), ratios.end());
    const size_t n = ratios.size();
    d.median_final_over_initial_v =
        n % 2 ? ratios[n / 2] : 0.5 * (ratios[n / 2 - 1] + ratios[n / 2]);
  }
  return d;
}

}  // namespace cwp
