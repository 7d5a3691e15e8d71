#include "cwp/render/scene_renderer.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <string>

#include "cwp/core/error.h"
#include "cwp/core/test_paths.h"
#include "cwp/render/image_io.h"
#include "cwp/sim/scenario.h"

namespace cwp {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Camera at p_W looking along -x_W (at the wall), image right = +y_W, then rotated
// by yaw (about z_W) and pitch_down.
Eigen::Isometry3d LookAtWall(const Eigen::Vector3d& p_W, double yaw = 0, double pitch_down = 0) {
  VehicleState s;
  s.p_WB = p_W;
  s.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(kPi + yaw, Eigen::Vector3d::UnitZ()));
  CameraMount m;
  m.pitch_down_rad = pitch_down;
  return CameraPoseInWorld(s, m);
}

double Bilinear(const GrayImage& t, double j, double i) {
  const int j0 = static_cast<int>(j), i0 = static_cast<int>(i);
  const int j1 = std::min(j0 + 1, t.width - 1), i1 = std::min(i0 + 1, t.height - 1);
  const double a = j - j0, b = i - i0;
  return (1 - b) * ((1 - a) * t.at(j0, i0) + a * t.at(j1, i0)) +
         b * ((1 - a) * t.at(j0, i1) + a * t.at(j1, i1));
}

double StdDev(const GrayImage& g) {
  double m = 0, s = 0;
  for (auto p : g.pixels) m += p;
  m /= g.pixels.size();
  for (auto p : g.pixels) s += (p - m) * (p - m);
  return std::sqrt(s / g.pixels.size());
}

struct Comparison {
  double mean_abs = 0;
  double exact_fraction = 0;
  int count = 0;
};

// Compares the rendered painting with a direct sampling of the texture at the
// analytic pixel -> texture mapping: the pixel's ray hits the wall x_W = 0 at
// (0, y, z); painting coordinates tu = (y + w/2) / w, tv = (h_c - z + h/2) / h;
// texel (j, i) = (tu (W - 1), tv (H - 1)). Pixels within one texel of the
// painting border are skipped.
Comparison CompareWithAnalytic(const SceneRenderer& r, const Eigen::Isometry3d& X_WC,
                               bool bilinear) {
  const GrayImage img = r.Render(X_WC);
  const GrayImage& tex = r.painting_texture(0);
  const CameraIntrinsics& k = r.intrinsics();
  const double w = r.options().painting_width_m, h = r.painting_height_m();
  const double hc = r.options().painting_centre_W.z();
  Comparison c;
  double sum = 0;
  int exact = 0;
  for (int v = 0; v < k.height; ++v)
    for (int u = 0; u < k.width; ++u) {
      const Eigen::Vector3d d_W = X_WC.linear() * k.UnprojectRay({u, v});
      const double t = -X_WC.translation().x() / d_W.x();
      if (!(t > 0)) continue;
      const Eigen::Vector3d p = X_WC.translation() + t * d_W;
      const double j = (p.y() + w / 2) / w * (tex.width - 1);
      const double i = (hc - p.z() + h / 2) / h * (tex.height - 1);
      if (j < 1 || i < 1 || j > tex.width - 2 || i > tex.height - 2) continue;
      const double expected =
          bilinear ? Bilinear(tex, j, i) : tex.at(static_cast<int>(j), static_cast<int>(i));
      const double diff = std::abs(img.at(u, v) - expected);
      sum += diff;
      exact += diff <= (bilinear ? 1.0 : 0.5);  // ViSP truncates bilinear results
      ++c.count;
    }
  c.mean_abs = sum / std::max(1, c.count);
  c.exact_fraction = static_cast<double>(exact) / std::max(1, c.count);
  return c;
}

TEST(SceneRendererTest, DefaultSceneLoads) {
  SceneRenderer r(SceneOptions{}, CameraIntrinsics::PaperSim());
  EXPECT_EQ(r.painting_texture().width, 558);
  EXPECT_EQ(r.painting_texture().height, 560);
  EXPECT_NEAR(r.painting_height_m(), 1.8 * 560 / 558, 1e-12);
  EXPECT_GT(r.num_painting_levels(), 3);
}

// The test: a rendered frame of a known fronto-parallel pose matches the
// analytic homography mapping of the texture.
TEST(SceneRendererTest, FrontoParallelMatchesAnalyticHomography) {
  for (bool bilinear : {false, true}) {
    SceneOptions o;
    o.bilinear = bilinear;
    SceneRenderer r(o, CameraIntrinsics::PaperSim());
    const Eigen::Isometry3d X_WC = LookAtWall({1.5, 0, 1.5});
    ASSERT_EQ(r.PaintingLevel(X_WC), 0);  // 432 px across 558 texels: finest level
    const Comparison c = CompareWithAnalytic(r, X_WC, bilinear);
    EXPECT_GT(c.count, 100000);
    // Threshold: 1 gray level mean absolute difference (it is ~0: the mapping is
    // exact; only rounding and float differences at texel boundaries remain).
    EXPECT_LT(c.mean_abs, 1.0) << "bilinear=" << bilinear;
    EXPECT_GT(c.exact_fraction, 0.95) << "bilinear=" << bilinear;
    std::printf("bilinear=%d: mean |rendered - analytic| = %.3f over %d px, %.4f within 1 level\n",
                bilinear, c.mean_abs, c.count, c.exact_fraction);
  }
}

TEST(SceneRendererTest, ObliquePoseMatchesAnalyticHomography) {
  SceneOptions o;
  o.bilinear = true;
  SceneRenderer r(o, CameraIntrinsics::PaperSim());
  const Eigen::Isometry3d X_WC = LookAtWall({1.7, 0.4, 1.3}, 0.25, -0.1);
  ASSERT_EQ(r.PaintingLevel(X_WC), 0);
  const Comparison c = CompareWithAnalytic(r, X_WC, true);
  EXPECT_GT(c.count, 50000);
  EXPECT_LT(c.mean_abs, 1.0);
}

TEST(SceneRendererTest, FrameNeverBlankAroundScenarioBoxes) {
  for (const ScenarioOptions& s : {ScenarioOptions::RealFlight(), ScenarioOptions::Simulation()}) {
    SceneOptions o;
    o.painting_centre_W = {0, 0, s.painting_centre_height_m};
    for (const CameraIntrinsics& k :
         {CameraIntrinsics::TelloEdu().Scaled(64, 48), CameraIntrinsics::PaperSim().Scaled(64, 36),
          CameraIntrinsics::TelloEduCalibrated().Scaled(64, 48)}) {
      SceneRenderer r(o, k);
      const Eigen::Vector3d c = TargetPosition(s);
      for (int ix = -1; ix <= 1; ++ix)
        for (int iy = -1; iy <= 1; ++iy)
          for (int iz = -1; iz <= 1; ++iz)
            for (double tilt : {0.0, 0.35, -0.35}) {
              const Eigen::Vector3d p =
                  c + 0.5 * Eigen::Vector3d(ix * s.box_size_m.x(), iy * s.box_size_m.y(),
                                            iz * s.box_size_m.z());
              const GrayImage g = r.Render(LookAtWall(p, 0, tilt));
              EXPECT_GT(StdDev(g), 8.0) << s.preset << " at " << p.transpose() << " tilt " << tilt;
            }
    }
  }
}

TEST(SceneRendererTest, MipmapReducesAliasingAtLearningResolution) {
  // Reference: a 16x supersampled render box-filtered to 64x48.
  const CameraIntrinsics big = CameraIntrinsics::TelloEdu().Scaled(1024, 768);
  const CameraIntrinsics small = CameraIntrinsics::TelloEdu().Scaled(64, 48);
  SceneOptions o;
  SceneRenderer ref(o, big);
  SceneOptions no_mip = o;
  no_mip.mipmap = false;
  SceneRenderer with(o, small), without(no_mip, small);
  double err_with = 0, err_without = 0;
  for (double d : {1.5, 2.5, 4.0}) {
    const Eigen::Isometry3d X_WC = LookAtWall({d, 0.1, 1.45});
    const GrayImage R = ref.Render(X_WC), A = with.Render(X_WC), B = without.Render(X_WC);
    for (int v = 0; v < 48; ++v)
      for (int u = 0; u < 64; ++u) {
        double m = 0;
        for (int dv = 0; dv < 16; ++dv)
          for (int du = 0; du < 16; ++du) m += R.at(16 * u + du, 16 * v + dv);
        m /= 256;
        err_with += std::abs(A.at(u, v) - m);
        err_without += std::abs(B.at(u, v) - m);
      }
  }
  err_with /= 3 * 64 * 48;
  err_without /= 3 * 64 * 48;
  EXPECT_GT(with.PaintingLevel(LookAtWall({1.5, 0, 1.5})), 2);
  EXPECT_LT(err_with, err_without);
  EXPECT_LT(err_with, 12.0);
  RecordProperty("mean_abs_err_mipmap", std::to_string(err_with));
  RecordProperty("mean_abs_err_nomip", std::to_string(err_without));
  std::printf("mean abs error vs 16x supersampled: mipmap %.2f, none %.2f\n", err_with,
              err_without);
}

TEST(SceneRendererTest, DeterministicCloneAndRenderFn) {
  const CameraIntrinsics k = CameraIntrinsics::TelloEdu().Scaled(64, 48);
  SceneRenderer r(SceneOptions{}, k);
  const Eigen::Isometry3d X_WC = LookAtWall({2.0, 0.3, 1.6}, 0.1);
  const GrayImage a = r.Render(X_WC), b = r.Render(X_WC), c = r.Clone().Render(X_WC);
  EXPECT_EQ(a.pixels, b.pixels);
  EXPECT_EQ(a.pixels, c.pixels);
  SceneRenderer r2(SceneOptions{}, k);  // same wall seed
  EXPECT_EQ(a.pixels, r2.Render(X_WC).pixels);
  SceneOptions other;
  other.wall_seed = 2;
  EXPECT_NE(SceneRenderer(other, k).Render(LookAtWall({2.0, 5.0, 1.6})).pixels,
            r.Render(LookAtWall({2.0, 5.0, 1.6})).pixels);

  CameraMount rear;
  rear.yaw_rad = kPi;
  RenderFn fn;
  {
    SceneRenderer scoped(SceneOptions{}, k);
    fn = scoped.MakeRenderFn(rear);
  }                // fn outlives the renderer
  VehicleState s;  // yaw 0, as the simulator holds it
  s.p_WB = {1.5, 0, 1.5};
  const GrayImage f = fn(s);
  EXPECT_EQ(f.pixels, r.Render(CameraPoseInWorld(s, rear)).pixels);
  EXPECT_GT(StdDev(f), 20.0);
  // A front-facing camera on the yaw-0 vehicle looks away from the wall: uniform background.
  const GrayImage away = r.MakeRenderFn(CameraMount{})(s);
  EXPECT_EQ(StdDev(away), 0.0);
}

// Any pose renders (ViSP's near-plane clipping has crashed on planes behind the
// camera): random positions in front of and behind the wall, any yaw, steep pitch.
TEST(SceneRendererTest, RandomPosesRenderSafely) {
  const CameraIntrinsics k = CameraIntrinsics::TelloEdu().Scaled(64, 48);
  SceneRenderer r(SceneOptions{}, k);
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> x(-1.0, 20.0), y(-40.0, 40.0), z(-20.0, 30.0),
      yaw(-kPi, kPi), pitch(-1.4, 1.4), near(0.002, 0.3);
  for (int i = 0; i < 3000; ++i) {
    const Eigen::Vector3d p(i % 3 == 0 ? near(rng) : x(rng), y(rng), z(rng));
    const GrayImage g = r.Render(LookAtWall(p, yaw(rng), pitch(rng)));
    ASSERT_EQ(g.width * g.height, 64 * 48);
  }
}

TEST(SceneRendererTest, BadSceneFileRefused) {
  const std::filesystem::path dir =
      std::filesystem::path(cwp::testing_util::BinaryDir()) / "scene_renderer_test";
  std::filesystem::create_directories(dir);
  const CameraIntrinsics k = CameraIntrinsics::PaperSim().Scaled(64, 36);
  auto expect_refused = [&](const std::filesystem::path& p) {
    SceneOptions o;
    o.texture_path = p.string();
    try {
      SceneRenderer r(o, k);
      ADD_FAILURE() << "accepted " << p;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(p.string()), std::string::npos) << e.what();
    }
  };
  expect_refused(dir / "does_not_exist.png");
  {
    std::ofstream(dir / "not_an_image.png") << "this is not a PNG file\n";
    std::ofstream(dir / "empty.png");
  }
  expect_refused(dir / "not_an_image.png");
  expect_refused(dir / "empty.png");
  expect_refused(dir);  // a directory
  // Truncated PNG.
  {
    std::ifstream in(DefaultScenePath(), std::ios::binary);
    std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    std::ofstream(dir / "truncated.png", std::ios::binary) << bytes.substr(0, 2000);
  }
  expect_refused(dir / "truncated.png");
  SceneOptions bad;
  bad.painting_width_m = -1;
  EXPECT_THROW(SceneRenderer(bad, k), Error);
}

}  // namespace
}  // namespace cwp
