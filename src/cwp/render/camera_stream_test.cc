#include "cwp/render/camera_stream.h"

#include <gtest/gtest.h>

#include <cmath>

#include "cwp/core/error.h"
#include "cwp/sim/scenario.h"

namespace cwp {
namespace {

constexpr double kRate = 30.0;

// A renderer whose every pixel is the frame index round(t * 30) (mod 256).
RenderFn IndexRenderer() {
  return [](const VehicleState& s) {
    return GrayImage(16, 12, static_cast<std::uint8_t>(std::lround(s.t * kRate) % 256));
  };
}
// Vertical stripes, 2 px wide: blur along u removes them, blur along v does not.
RenderFn StripeRenderer() {
  return [](const VehicleState&) {
    GrayImage g(64, 48);
    for (int v = 0; v < 48; ++v)
      for (int u = 0; u < 64; ++u) g.at(u, v) = ((u / 2) % 2) ? 220 : 30;
    return g;
  };
}
VehicleState AtTime(int k) {
  VehicleState s;
  s.t = k / kRate;
  s.p_WB = {1.5, 0.0, 1.5};
  s.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(kFacingPaintingYaw, Eigen::Vector3d::UnitZ()));
  return s;
}
double RowContrast(const GrayImage& g) {  // mean |I(u+1,v) - I(u,v)|
  double s = 0;
  for (int v = 0; v < g.height; ++v)
    for (int u = 0; u + 1 < g.width; ++u) s += std::abs(g.at(u + 1, v) - g.at(u, v));
  return s / (g.height * (g.width - 1));
}
const CameraIntrinsics kCam = CameraIntrinsics::TelloEdu().Scaled(64, 48);

TEST(CameraStreamTest, IdentityDeliversTheCleanFrame) {
  CameraStreamOptions o;
  EXPECT_TRUE(o.IsIdentity());
  auto stream = MakeCameraStream(IndexRenderer(), kCam, CameraMount(), o, 1);
  for (int k = 0; k < 10; ++k) EXPECT_EQ(stream(AtTime(k)).pixels[0], k);
}

TEST(CameraStreamTest, LatencyDelaysByWholeFrames) {
  CameraStreamOptions o;
  o.latency_s = 0.1;  // 3 frames at 30 Hz
  auto stats = std::make_shared<CameraStreamStats>();
  auto stream = MakeCameraStream(IndexRenderer(), kCam, CameraMount(), o, 1, stats);
  for (int k = 0; k < 20; ++k) EXPECT_EQ(stream(AtTime(k)).pixels[0], std::max(0, k - 3)) << k;
  EXPECT_EQ(stats->captures, 20);
  EXPECT_EQ(stats->dropped, 0);
  EXPECT_EQ(stats->stale, 19);  // every call after the first delivers an older frame
}

TEST(CameraStreamTest, DropsRepeatThePreviousFrameAtTheConfiguredRate) {
  CameraStreamOptions o;
  o.frame_drop_probability = 0.3;
  auto stats = std::make_shared<CameraStreamStats>();
  auto stream = MakeCameraStream(IndexRenderer(), kCam, CameraMount(), o, 7, stats);
  int previous = -1, repeats = 0;
  std::vector<int> delivered;
  for (int k = 0; k < 3000; ++k) {
    const int got = stream(AtTime(k)).pixels[0];
    const int expected_new = k % 256;
    // Either the fresh frame, or the one delivered before (never a frame from the future).
    if (got != expected_new) {
      EXPECT_EQ(got, previous) << k;
      ++repeats;
    }
    previous = got;
    delivered.push_back(got);
  }
  EXPECT_EQ(stats->dropped, repeats);
  EXPECT_NEAR(repeats / 3000.0, 0.3, 0.03);
  EXPECT_EQ(delivered[0], 0);  // the first capture is never dropped

  // Same seed: the same drops; another seed: different ones.
  auto again = MakeCameraStream(IndexRenderer(), kCam, CameraMount(), o, 7);
  auto other = MakeCameraStream(IndexRenderer(), kCam, CameraMount(), o, 8);
  int same = 0, differ = 0;
  for (int k = 0; k < 300; ++k) {
    same += again(AtTime(k)).pixels[0] == delivered[k];
    differ += other(AtTime(k)).pixels[0] != delivered[k];
  }
  EXPECT_EQ(same, 300);
  EXPECT_GT(differ, 20);
}

TEST(CameraStreamTest, MotionBlurFollowsTheImagePlaneVelocity) {
  CameraStreamOptions o;
  o.perturbation.motion_blur_exposure_s = 0.05;
  auto stream = MakeCameraStream(StripeRenderer(), kCam, CameraMount(), o, 1);
  VehicleState s = AtTime(0);
  const double sharp = RowContrast(stream(s));
  EXPECT_NEAR(sharp, RowContrast(StripeRenderer()(s)), 1e-12);  // at rest: no blur
  // Sideways at 2 m/s, 1.5 m from the wall: |d| = 0.05 fx 2 / 1.5 ~ 2.4 px along u.
  s = AtTime(1);
  s.v_WB = {0.0, 2.0, 0.0};
  EXPECT_LT(RowContrast(stream(s)), 0.6 * sharp);
  // Vertically: the blur runs along the stripes and leaves them.
  s = AtTime(2);
  s.v_WB = {0.0, 0.0, 2.0};
  EXPECT_NEAR(RowContrast(stream(s)), sharp, 0.02 * sharp);
}

TEST(CameraStreamTest, NoiseIsFreshEveryFrameAndSeeded) {
  CameraStreamOptions o;
  o.perturbation.noise_sigma = 5.0;
  auto a = MakeCameraStream(StripeRenderer(), kCam, CameraMount(), o, 3);
  auto b = MakeCameraStream(StripeRenderer(), kCam, CameraMount(), o, 3);
  const GrayImage a0 = a(AtTime(0)), a1 = a(AtTime(1));
  EXPECT_NE(a0.pixels, a1.pixels);
  EXPECT_EQ(b(AtTime(0)).pixels, a0.pixels);
  EXPECT_EQ(b(AtTime(1)).pixels, a1.pixels);
}

TEST(CameraStreamTest, WallDepthAlongTheOpticalAxis) {
  const Eigen::Isometry3d facing = CameraPoseInWorld(AtTime(0), CameraMount());
  EXPECT_NEAR(WallDepthAlongAxis(facing), 1.5, 1e-12);
  // Turned 60 degrees away from the wall normal: the axis meets it at 1.5 / cos 60.
  VehicleState s = AtTime(0);
  s.q_WB = Eigen::Quaterniond(
      Eigen::AngleAxisd(kFacingPaintingYaw + M_PI / 3, Eigen::Vector3d::UnitZ()));
  EXPECT_NEAR(WallDepthAlongAxis(CameraPoseInWorld(s, CameraMount())), 3.0, 1e-9);
  // Facing away: the fallback.
  s.q_WB = Eigen::Quaterniond::Identity();
  EXPECT_EQ(WallDepthAlongAxis(CameraPoseInWorld(s, CameraMount()), 7.0), 7.0);
}

TEST(CameraStreamTest, RefusesInvalidOptionsAndBackwardsTime) {
  CameraStreamOptions o;
  o.frame_drop_probability = 1.0;
  EXPECT_THROW(MakeCameraStream(IndexRenderer(), kCam, CameraMount(), o, 1), Error);
  o = {};
  o.latency_s = -0.1;
  EXPECT_THROW(MakeCameraStream(IndexRenderer(), kCam, CameraMount(), o, 1), Error);
  o = {};
  auto stream = MakeCameraStream(IndexRenderer(), kCam, CameraMount(), o, 1);
  stream(AtTime(5));
  EXPECT_THROW(stream(AtTime(4)), Error);
}

}  // namespace
}  // namespace cwp
