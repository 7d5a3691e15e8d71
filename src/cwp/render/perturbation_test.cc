#include "cwp/render/perturbation.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "cwp/core/error.h"

namespace cwp {
namespace {

GrayImage Pattern(int w, int h) {
  GrayImage g(w, h);
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u)
      g.at(u, v) = static_cast<std::uint8_t>(((u / 4 + v / 4) % 2) ? 200 : 50);
  return g;
}
double Mean(const GrayImage& g) {
  double m = 0;
  for (auto p : g.pixels) m += p;
  return m / g.pixels.size();
}

double StdDev(const GrayImage& g) {
  const double m = Mean(g);
  double s = 0;
  for (auto p : g.pixels) s += (p - m) * (p - m);
  return std::sqrt(s / g.pixels.size());
}

TEST(PerturbationTest, SeededAndDeterministic) {
  const GrayImage in = Pattern(64, 48);
  PerturbationOptions o;
  o.brightness = 10;
  o.contrast = 0.8;
  o.noise_sigma = 5;
  o.blur_sigma = 0.7;
  o.box_blur_radius = 1;
  o.num_patches = 3;
  o.motion_blur_exposure_s = 0.02;
  const Eigen::Vector2d motion(200, -50);  // [px/s]
  const GrayImage a = Perturb(in, o, 7, motion), b = Perturb(in, o, 7, motion);
  EXPECT_EQ(a.pixels, b.pixels);
  EXPECT_NE(a.pixels, Perturb(in, o, 8, motion).pixels);
  EXPECT_EQ(AddGaussianNoise(in, 3, 1).pixels, AddGaussianNoise(in, 3, 1).pixels);
  EXPECT_NE(AddGaussianNoise(in, 3, 1).pixels, AddGaussianNoise(in, 3, 2).pixels);
  EXPECT_EQ(AddOccludingPatches(in, 4, 0.1, 0.3, 5).pixels,
            AddOccludingPatches(in, 4, 0.1, 0.3, 5).pixels);
  EXPECT_NE(AddOccludingPatches(in, 4, 0.1, 0.3, 5).pixels,
            AddOccludingPatches(in, 4, 0.1, 0.3, 6).pixels);
  EXPECT_EQ(Perturb(in, PerturbationOptions{}, 3).pixels, in.pixels);  // default = identity
}

TEST(PerturbationTest, Effects) {
  const GrayImage in = Pattern(64, 48);
  EXPECT_NEAR(Mean(AdjustBrightnessContrast(in, 20, 1)), Mean(in) + 20, 1e-9);
  const GrayImage flat = AdjustBrightnessContrast(in, 0, 0);
  for (auto p : flat.pixels) EXPECT_EQ(p, 128);
  // Noise: sample std dev close to sigma on a mid-gray image.
  const GrayImage noisy = AddGaussianNoise(GrayImage(200, 200, 128), 10, 3);
  double s = 0;
  for (auto p : noisy.pixels) s += (p - 128.0) * (p - 128.0);
  EXPECT_NEAR(std::sqrt(s / noisy.pixels.size()), 10.0, 0.3);
  // Blurs keep the mean of a pattern and reduce its contrast.
  for (const GrayImage& g : {BoxBlur(in, 2), GaussianBlur(in, 1.5)}) {
    EXPECT_NEAR(Mean(g), Mean(in), 2.0);
    EXPECT_LT(StdDev(g), 0.8 * StdDev(in));
  }
  // Motion blur along u leaves a pattern constant along u unchanged; along v it blurs it.
  GrayImage stripes(32, 32);
  for (int v = 0; v < 32; ++v)
    for (int u = 0; u < 32; ++u) stripes.at(u, v) = (v / 3) % 2 ? 220 : 30;
  EXPECT_EQ(MotionBlur(stripes, {6, 0}).pixels, stripes.pixels);
  EXPECT_NE(MotionBlur(stripes, {0, 6}).pixels, stripes.pixels);
  EXPECT_EQ(MotionBlur(stripes, {0.2, 0.1}).pixels, stripes.pixels);  // below half a pixel
  // Patches change something.
  EXPECT_NE(AddOccludingPatches(in, 2, 0.2, 0.4, 1).pixels, in.pixels);
  EXPECT_THROW(AddOccludingPatches(in, 2, 0.5, 0.2, 1), Error);
  EXPECT_THROW(AddGaussianNoise(in, -1, 1), Error);
}

TEST(PerturbationTest, MotionBlurProportionalToSpeed) {
  const CameraIntrinsics k = CameraIntrinsics::PaperSim();
  CameraMount m;
  VehicleState s;
  const Eigen::Isometry3d X_WC = CameraPoseInWorld(s, m);  // looking along +x_W
  // Moving left (+y_W) = camera moving along -x_C: the scene moves right in the image.
  const Eigen::Vector2d d1 =
      MotionBlurDisplacement(k, X_WC, {0, 1, 0}, Eigen::Vector3d::Zero(), 2.0, 0.01);
  const Eigen::Vector2d d2 =
      MotionBlurDisplacement(k, X_WC, {0, 2, 0}, Eigen::Vector3d::Zero(), 2.0, 0.01);
  EXPECT_NEAR(d1.x(), 360 * 1.0 / 2.0 * 0.01, 1e-12);
  EXPECT_NEAR(d1.y(), 0, 1e-12);
  EXPECT_TRUE(d2.isApprox(2 * d1));
}

}  // namespace
}  // namespace cwp
