#include "cwp/render/photometric_vs.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>

#include "cwp/core/error.h"
#include "cwp/evaluation/evaluation.h"
#include "cwp/render/scene_renderer.h"
#include "cwp/sim/scenario.h"

namespace cwp {
namespace {

// Learning-size camera: the Tello EDU field of view at 64x48.
CameraIntrinsics Intrinsics() { return CameraIntrinsics::TelloEdu().Scaled(64, 48); }

EvaluationOptions Options() {
  EvaluationOptions o;
  o.scenario = ScenarioOptions::RealFlight();
  o.vehicle = "kinematic";
  o.seed = 3;
  return o;
}

struct Fixture {
  EvaluationOptions options = Options();
  Eigen::Vector3d r_star = TargetPosition(options.scenario);
  CameraMount mount;
  SceneRenderer renderer{SceneOptions(), Intrinsics()};
  RenderFn render = renderer.MakeRenderFn(mount);
  PhotometricVsOptions pvs;
  ControllerFactory factory;
  Fixture() {
    pvs.depth_m = options.scenario.target_distance_m;
    VehicleState s;
    s.p_WB = r_star;
    s.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(kFacingPaintingYaw, Eigen::Vector3d::UnitZ()));
    factory = MakePhotometricVsController(render(s), Intrinsics(), mount, pvs);
  }
  RunResult Run(const Eigen::Vector3d& offset) const {
    return RunEpisode(options, factory(), render, r_star + offset, 1);
  }
};

const Fixture& F() {
  static const Fixture f;
  return f;
}

TEST(PhotometricVs, AtDesiredPoseCommandIsZero) {
  const Fixture& f = F();
  VehicleState s;
  s.p_WB = f.r_star;
  s.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(kFacingPaintingYaw, Eigen::Vector3d::UnitZ()));
  Observation obs{0.0, f.render(s), s};
  const VelocityController c = f.factory();
  const Eigen::Vector3d v = c(obs);
  EXPECT_LT(v.norm(), 1e-12);
  const int n = 200;
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < n; ++i) c(obs);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf("[ info ] %dx%d: %.3f ms per control step (controller only)\n", obs.image.width,
              obs.image.height, 1e3 * wall / n);
}

TEST(PhotometricVs, CommandPointsTowardsTargetForSmallOffsets) {
  const Fixture& f = F();
  for (int axis = 0; axis < 3; ++axis)
    for (double sign : {-1.0, 1.0}) {
      VehicleState s;
      s.p_WB = f.r_star + sign * 0.02 * Eigen::Vector3d::Unit(axis);
      s.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(kFacingPaintingYaw, Eigen::Vector3d::UnitZ()));
      const Eigen::Vector3d v = f.factory()(Observation{0.0, f.render(s), s});
      EXPECT_LT(sign * v[axis], 0.0)
          << "axis " << axis << " sign " << sign << " v " << v.transpose();
    }
}

TEST(PhotometricVs, ConvergesFrom2cmOffsetInEachAxis) {
  const Fixture& f = F();
  const auto t0 = std::chrono::steady_clock::now();
  EvaluationOptions o = f.options;
  o.stop_on_converge = false;  // fly the whole time limit: it must stay
  o.time_limit_s = 10.0;
  o.trajectory_stride = 1;
  const RunResult r =
      RunEpisode(o, f.factory(), f.render, f.r_star + Eigen::Vector3d(0.02, 0.02, 0.02), 1);
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::printf(
      "[ info ] 2 cm start: converged %d, t_c %.2f s, final error %.5f m, %d steps, "
      "%.3f ms per step (render + control)\n",
      r.converged, r.time_to_converge_s, r.final_error_m, r.steps, 1e3 * wall / r.steps);
  double max_err_after_2s = 0;
  for (const auto& p : r.trajectory)
    if (p.t >= 2.0) max_err_after_2s = std::max(max_err_after_2s, (p.p - f.r_star).norm());
  std::printf("[ info ] max error after 2 s %.5f m\n", max_err_after_2s);
  EXPECT_TRUE(r.converged);
  EXPECT_EQ(r.steps, 300);
  EXPECT_LT(r.final_error_m, 0.01);
  EXPECT_LT(max_err_after_2s, 0.01);
}

// Measured basin (DISABLED_MeasureBasin, 64x48, kinematic vehicle, 30 s limit):
// along single axes it converges up to x -0.94/+0.98 m (depth), y -0.50/+0.46 m
// (lateral), z -0.66/+0.72 m (vertical); along (0, 0.5, 0.3) up to 0.85 x it,
// along (1, 1, 1) up to 0.30 m per axis. Far wider than the issue's ~2 cm (with
// rotation, at full resolution): only 3 dof, no rotation/translation coupling,
// and a 64x48 image is a strongly low-passed one. These tests pin it down.
TEST(PhotometricVs, ConvergesWithinMeasuredBasin) {
  const Fixture& f = F();
  for (const Eigen::Vector3d& d :
       {Eigen::Vector3d(0.8, 0, 0), Eigen::Vector3d(-0.8, 0, 0), Eigen::Vector3d(0, 0.4, 0),
        Eigen::Vector3d(0, -0.4, 0), Eigen::Vector3d(0, 0, 0.6), Eigen::Vector3d(0, 0, -0.6),
        Eigen::Vector3d(0.25, 0.25, 0.25)}) {
    const RunResult r = f.Run(d);
    EXPECT_TRUE(r.converged) << d.transpose();
    EXPECT_LT(r.final_error_m, 0.05) << d.transpose();
  }
}

TEST(PhotometricVs, DoesNotConvergeFromLargeOffsets) {
  const Fixture& f = F();
  for (const Eigen::Vector3d& d :
       {Eigen::Vector3d(0, 0.5, 0.3), Eigen::Vector3d(0, 0.6, 0), Eigen::Vector3d(0, -0.6, 0),
        Eigen::Vector3d(0, 0, 0.8), Eigen::Vector3d(0.4, 0.4, 0.4)}) {
    const RunResult r = f.Run(d);
    std::printf("[ info ] start offset (%.2f, %.2f, %.2f) m: converged %d, final error %.4f m\n",
                d.x(), d.y(), d.z(), r.converged, r.final_error_m);
    EXPECT_FALSE(r.converged) << d.transpose();
    EXPECT_GT(r.final_error_m, 0.05) << d.transpose();
  }
}

TEST(PhotometricVs, RejectsBadInput) {
  EXPECT_THROW(MakePhotometricVsController(GrayImage(10, 10), Intrinsics(), CameraMount()), Error);
  PhotometricVsOptions o;
  o.mu = -1;
  EXPECT_THROW(o.Validate(), Error);
}

// Basin measurement (slow; run with --gtest_also_run_disabled_tests).
TEST(PhotometricVs, DISABLED_MeasureBasin) {
  const Fixture& f = F();
  for (int axis = 0; axis < 3; ++axis)
    for (double sign : {-1.0, 1.0}) {
      double largest = 0;
      for (double d = 0.02; d <= 1.0; d += 0.02) {
        const RunResult r = f.Run(sign * d * Eigen::Vector3d::Unit(axis));
        if (!r.converged) break;
        largest = d;
      }
      std::printf("[ info ] axis %d sign %+.0f: largest converging offset %.2f m\n", axis, sign,
                  largest);
    }
  // Along the directions of the large offset (0, 0.5, 0.3) and of (1, 1, 1).
  for (const Eigen::Vector3d& dir : {Eigen::Vector3d(0, 0.5, 0.3), Eigen::Vector3d(1, 1, 1)}) {
    double largest = 0;
    for (double k = 0.05; k <= 2.0; k += 0.05) {
      if (!f.Run(k * dir).converged) break;
      largest = k;
    }
    std::printf("[ info ] direction (%.1f, %.1f, %.1f): converges up to %.2f x it\n", dir.x(),
                dir.y(), dir.z(), largest);
  }
}

}  // namespace
}  // namespace cwp
