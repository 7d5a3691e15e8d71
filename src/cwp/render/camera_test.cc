#include "cwp/render/camera.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "cwp/core/error.h"

namespace cwp {
namespace {

constexpr double kPi = 3.14159265358979323846;

TEST(CameraTest, ProjectUnprojectRoundTrip) {
  for (const CameraIntrinsics& k :
       {CameraIntrinsics::PaperSim(), CameraIntrinsics::TelloEdu(),
        CameraIntrinsics::TelloEduCalibrated(), CameraIntrinsics::TelloEdu().Scaled(64, 48)}) {
    std::mt19937_64 rng(42);
    std::uniform_real_distribution<double> u(-0.5, k.width - 0.5), v(-0.5, k.height - 0.5),
        z(0.05, 50.0);
    for (int i = 0; i < 1000; ++i) {
      const Eigen::Vector2d px(u(rng), v(rng));
      const double depth = z(rng);
      const Eigen::Vector3d p = k.Unproject(px, depth);
      EXPECT_NEAR(p.z(), depth, 1e-12);
      EXPECT_LT((k.Project(p) - px).norm(), 1e-9);
      const Eigen::Vector3d ray = k.UnprojectRay(px);
      EXPECT_NEAR(ray.norm(), 1.0, 1e-12);
      EXPECT_LT((k.Project(ray * 3.7) - px).norm(), 1e-9);
      // And the other direction: point -> pixel -> point at its depth.
      EXPECT_LT((k.Unproject(k.Project(p), p.z()) - p).norm(), 1e-9 * depth);
    }
  }
}

TEST(CameraTest, PresetFieldsOfView) {
  const auto sim = CameraIntrinsics::PaperSim();
  EXPECT_EQ(sim.width, 720);
  EXPECT_EQ(sim.height, 405);
  EXPECT_NEAR(sim.HorizontalFov() * 180 / kPi, 90.0, 0.01);
  const auto tello = CameraIntrinsics::TelloEdu();
  EXPECT_EQ(tello.width, 960);
  EXPECT_EQ(tello.height, 720);
  const double diag = 2 * std::atan(std::hypot(480.0, 360.0) / tello.fx) * 180 / kPi;
  EXPECT_NEAR(diag, 82.6, 1e-6);
  EXPECT_NEAR(tello.fx, 683.0, 0.1);
  const auto cal = CameraIntrinsics::TelloEduCalibrated();
  EXPECT_NEAR(2 * std::atan(std::hypot(480.0, 360.0) / std::sqrt(cal.fx * cal.fy)) * 180 / kPi,
              66.2, 0.1);
  // Scaling keeps the field of view.
  const auto small =
      tello.Scaled(CameraIntrinsics::kLearningWidth, CameraIntrinsics::kLearningHeight);
  EXPECT_EQ(small.width, 64);
  EXPECT_EQ(small.height, 48);
  EXPECT_NEAR(small.HorizontalFov(), tello.HorizontalFov(), 1e-12);
  EXPECT_NEAR(small.VerticalFov(), tello.VerticalFov(), 1e-12);
  EXPECT_NEAR(small.cx, 31.5, 1e-12);
  EXPECT_THROW(tello.Scaled(0, 10), Error);
}

TEST(CameraTest, MountAndWorldPose) {
  CameraMount front;
  const Eigen::Isometry3d X_BC = front.X_BC();
  EXPECT_TRUE(X_BC.linear().col(2).isApprox(Eigen::Vector3d::UnitX()));   // optical axis = x_B
  EXPECT_TRUE(X_BC.linear().col(0).isApprox(-Eigen::Vector3d::UnitY()));  // image right = -y_B
  EXPECT_TRUE(X_BC.linear().col(1).isApprox(-Eigen::Vector3d::UnitZ()));  // image down = -z_B
  EXPECT_NEAR(X_BC.linear().determinant(), 1.0, 1e-12);

  CameraMount pitched;
  pitched.pitch_down_rad = 0.3;
  const Eigen::Vector3d axis = pitched.X_BC().linear().col(2);
  EXPECT_NEAR(axis.z(), -std::sin(0.3), 1e-12);  // looks down
  EXPECT_NEAR(axis.x(), std::cos(0.3), 1e-12);

  // Vehicle at r* = (1.5, 0, 1.5) yawed by pi, looking at the painting along -x_W.
  VehicleState s;
  s.p_WB = {1.5, 0, 1.5};
  s.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(kPi, Eigen::Vector3d::UnitZ()));
  CameraMount m;
  m.p_BC = {0.1, 0, 0};
  const Eigen::Isometry3d X_WC = CameraPoseInWorld(s, m);
  EXPECT_TRUE(X_WC.linear().col(2).isApprox(-Eigen::Vector3d::UnitX()));
  EXPECT_TRUE(X_WC.linear().col(0).isApprox(Eigen::Vector3d::UnitY()));  // image right = +y_W
  EXPECT_TRUE(X_WC.translation().isApprox(Eigen::Vector3d(1.4, 0, 1.5)));
  // Same through a rear-facing mount on a yaw-0 vehicle.
  VehicleState s0;
  s0.p_WB = {1.5, 0, 1.5};
  CameraMount rear;
  rear.yaw_rad = kPi;
  EXPECT_TRUE(
      CameraPoseInWorld(s0, rear).linear().isApprox(CameraPoseInWorld(s, CameraMount{}).linear()));
}

}  // namespace
}  // namespace cwp
