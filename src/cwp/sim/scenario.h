#pragma once
// The visual-servoing scenario (paper section 4): a desired pose r* facing the
// painting, start positions on an equally spaced grid in a box centred on r*,
// and the admissible controller c_0 = PBVS on the true position.
//
// World frame W (z-up): the painting hangs on the wall plane x_W = 0, facing +x_W;
// its centre is at (0, 0, painting_centre_height_m). r* is at distance
// `target_distance_m` in front of it, at the same height: r* = (d, 0, h). The box
// extends along y_W (width) and z_W (height) and along x_W (depth).
#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

namespace cwp {

struct ScenarioOptions {
  std::string preset =
      "real";  ///< "real" (1.6 m x 0.8 m, 97 starts) or "sim" (22 m x 8 m, 301); defaults = real
  double target_distance_m = 1.5;  ///< r* distance from the painting [m]
  double painting_centre_height_m = 1.5;
  Eigen::Vector3d box_size_m{0.6, 1.6, 0.8};  ///< (depth x, width y, height z), centred on r*
  Eigen::Vector3i grid_points{3, 11, 3};      ///< points per axis; the farthest num_starts are used
  int num_starts = 97;                        ///< grid points used (nearest-to-r* excluded first)
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
  /// The paper's presets.
  static ScenarioOptions RealFlight();  ///< 1.6 m x 0.8 m box, 97 trajectories
  static ScenarioOptions Simulation();  ///< 22 m x 8 m box, 301 trajectories
};

/// r* [m] in W.
Eigen::Vector3d TargetPosition(const ScenarioOptions& s);
/// The heading [rad] the vehicle holds so that its front (x_B) faces the painting
/// (-x_W): pi.
constexpr double kFacingPaintingYaw = 3.14159265358979323846;
/// Equally spaced grid starts in the box (W, [m]); exactly s.num_starts of them,
/// the points closest to r* (and r* itself) left out when the grid has more.
std::vector<Eigen::Vector3d> GridStarts(const ScenarioOptions& s);
/// Uniform random starts in the same box, seeded; rejects points within 5 cm of r*.
std::vector<Eigen::Vector3d> RandomStarts(const ScenarioOptions& s, int count, std::uint64_t seed);
/// Extrapolation starts: uniform in the box scaled by `scale` (> 1) about r*,
/// outside the training box, seeded (a stream apart from RandomStarts').
std::vector<Eigen::Vector3d> ExtrapolationStarts(const ScenarioOptions& s, int count,
                                                 std::uint64_t seed, double scale);

/// PBVS: v = -gain (r - r*), each component saturated at v_max (the admissible
/// c_0; the paper flies it with motion-capture positions).
struct PbvsOptions {
  double gain = 0.6;   ///< [1/s]
  double v_max = 0.5;  ///< [m/s] per axis
};
Eigen::Vector3d PbvsCommand(const Eigen::Vector3d& r_W, const Eigen::Vector3d& r_star_W,
                            const PbvsOptions& o);

}  // namespace cwp
