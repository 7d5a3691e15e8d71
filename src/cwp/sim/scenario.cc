#include "cwp/sim/scenario.h"

#include <algorithm>
#include <random>

#include "cwp/core/error.h"
#include "cwp/core/input_limits.h"

namespace cwp {

ScenarioOptions ScenarioOptions::RealFlight() {
  ScenarioOptions s;
  s.preset = "real";
  s.target_distance_m = 1.5;
  s.box_size_m = {0.6, 1.6, 0.8};  // 1.6 m wide x 0.8 m high, 0.6 m deep
  s.grid_points = {3, 11, 3};      // 99 points, r* and its nearest neighbour dropped
  s.num_starts = 97;
  return s;
}

ScenarioOptions ScenarioOptions::Simulation() {
  ScenarioOptions s;
  s.preset = "sim";
  // 22 m x 8 m at 12 m from the painting: at the widest start (11 m to the side)
  // the painting centre is 42 deg off the camera axis, so the scene (painting and
  // wall) must span about +-15 m around it to stay in a 90 deg field of view.
  s.target_distance_m = 12.0;
  s.painting_centre_height_m = 5.0;
  s.box_size_m = {4.0, 22.0, 8.0};
  s.grid_points = {3, 17, 6};  // 306 points, the 5 nearest r* dropped
  s.num_starts = 301;
  return s;
}

void ScenarioOptions::Validate() const {
  CWP_THROW_IF(!(target_distance_m > 0), "scenario target_distance_m must be > 0, got ",
               target_distance_m);
  CWP_THROW_IF(!(box_size_m.minCoeff() >= 0), "scenario box_size_m must be >= 0");
  CWP_THROW_IF(!(box_size_m.x() / 2 < target_distance_m),
               "scenario box reaches the wall: depth/2=", box_size_m.x() / 2,
               " m >= target_distance_m=", target_distance_m, " m");
  CWP_THROW_IF(grid_points.minCoeff() < 1, "scenario grid_points must be >= 1 per axis");
  // The product is formed in 64 bits and capped: 65537 x 65536 would overflow int.
  const std::int64_t total = CheckedProduct({grid_points.x(), grid_points.y(), grid_points.z()},
                                            "scenario grid_points", kMaxGridPoints);
  CWP_THROW_IF(num_starts < 1 || num_starts >= total, "scenario num_starts=", num_starts,
               " must be in [1, ", total - 1, "] for a ", grid_points.x(), "x", grid_points.y(),
               "x", grid_points.z(), " grid (r* itself is never a start)");
}

Eigen::Vector3d TargetPosition(const ScenarioOptions& s) {
  return {s.target_distance_m, 0.0, s.painting_centre_height_m};
}

std::vector<Eigen::Vector3d> GridStarts(const ScenarioOptions& s) {
  s.Validate();
  const Eigen::Vector3d r_star = TargetPosition(s);
  std::vector<Eigen::Vector3d> points;
  for (int i = 0; i < s.grid_points.x(); ++i)
    for (int j = 0; j < s.grid_points.y(); ++j)
      for (int k = 0; k < s.grid_points.z(); ++k) {
        Eigen::Vector3d p;
        const int idx[3] = {i, j, k};
        for (int a = 0; a < 3; ++a) {
          const int n = s.grid_points(a);
          p(a) = n == 1 ? 0.0 : s.box_size_m(a) * (static_cast<double>(idx[a]) / (n - 1) - 0.5);
        }
        points.push_back(r_star + p);
      }
  // Keep the num_starts points farthest from r* (ties keep grid order).
  std::stable_sort(points.begin(), points.end(), [&](const auto& a, const auto& b) {
    return (a - r_star).norm() > (b - r_star).norm() + 1e-12;
  });
  points.resize(s.num_starts);
  return points;
}

std::vector<Eigen::Vector3d> RandomStarts(const ScenarioOptions& s, int count, std::uint64_t seed) {
  s.Validate();
  CWP_THROW_IF(count < 0, "random start count must be >= 0, got ", count);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(-0.5, 0.5);
  const Eigen::Vector3d r_star = TargetPosition(s);
  std::vector<Eigen::Vector3d> out;
  while (static_cast<int>(out.size()) < count) {
    const Eigen::Vector3d p(unit(rng) * s.box_size_m.x(), unit(rng) * s.box_size_m.y(),
                            unit(rng) * s.box_size_m.z());
    if (p.norm() >= 0.05) out.push_back(r_star + p);
  }
  return out;
}

std::vector<Eigen::Vector3d> ExtrapolationStarts(const ScenarioOptions& s, int count,
                                                 std::uint64_t seed, double scale) {
  s.Validate();
  CWP_THROW_IF(count < 0, "extrapolation start count must be >= 0, got ", count);
  CWP_THROW_IF(!(scale > 1.0) || !std::isfinite(scale), "extrapolation scale must be > 1, got ",
               scale);
  std::mt19937_64 rng(seed ^ 0xA5A5A5A5F00DULL);
  std::uniform_real_distribution<double> unit(-0.5, 0.5);
  const Eigen::Vector3d r_star = TargetPosition(s);
  std::vector<Eigen::Vector3d> out;
  while (static_cast<int>(out.size()) < count) {
    const Eigen::Vector3d p =
        scale * Eigen::Vector3d(unit(rng) * s.box_size_m.x(), unit(rng) * s.box_size_m.y(),
                                unit(rng) * s.box_size_m.z());
    const bool inside = (p.cwiseAbs().array() <= 0.5 * s.box_size_m.array()).all();
    if (!inside) out.push_back(r_star + p);
  }
  return out;
}

Eigen::Vector3d PbvsCommand(const Eigen::Vector3d& r_W, const Eigen::Vector3d& r_star_W,
                            const PbvsOptions& o) {
  const Eigen::Vector3d v = -o.gain * (r_W - r_star_W);
  return v.cwiseMax(-o.v_max).cwiseMin(o.v_max);
}

}  // namespace cwp
