// ViSP lives only in this translation unit (compiled as C++17; see CMakeLists).
#include "cwp/render/scene_renderer.h"

#include <visp3/core/vpCameraParameters.h>
#include <visp3/core/vpColVector.h>
#include <visp3/core/vpHomogeneousMatrix.h>
#include <visp3/core/vpImage.h>
#include <visp3/robot/vpImageSimulator.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <memory>
#include <mutex>
#include <random>
#include <utility>

#include "cwp/core/error.h"
#include "cwp/render/image_io.h"

#if !defined(CWP_RENDER_DEFAULT_SCENE) || !defined(CWP_RENDER_INSTALLED_SCENE)
#error "CWP_RENDER_DEFAULT_SCENE and CWP_RENDER_INSTALLED_SCENE must be defined by the build"
#endif

namespace cwp {

std::string DefaultScenePath() {
  // The source tree's copy while it exists (a build tree), else the installed one.
  std::error_code ec;
  if (std::filesystem::exists(CWP_RENDER_DEFAULT_SCENE, ec)) return CWP_RENDER_DEFAULT_SCENE;
  return CWP_RENDER_INSTALLED_SCENE;
}

void SceneOptions::Validate() const {
  CWP_THROW_IF(!(painting_width_m > 0 && std::isfinite(painting_width_m)),
               "scene: painting_width_m must be > 0, got ", painting_width_m);
  CWP_THROW_IF(!painting_centre_W.allFinite(), "scene: non-finite painting_centre_W");
  CWP_THROW_IF(
      painting_centre_W.x() != 0.0,
      "scene: the painting must hang on the wall plane x_W = 0, got x = ", painting_centre_W.x());
  CWP_THROW_IF(!(wall_width_m > 0 && wall_height_m > 0), "scene: wall size must be > 0, got ",
               wall_width_m, " x ", wall_height_m);
  CWP_THROW_IF(!(wall_texels_per_m > 0), "scene: wall_texels_per_m must be > 0, got ",
               wall_texels_per_m);
  const double n = wall_width_m * wall_texels_per_m * wall_height_m * wall_texels_per_m;
  CWP_THROW_IF(n > 64e6, "scene: wall texture too large (", n, " texels > 64e6)");
}

GrayImage Downsample2x(const GrayImage& in) {
  const int w = std::max(1, in.width / 2), h = std::max(1, in.height / 2);
  GrayImage out(w, h);
  for (int v = 0; v < h; ++v) {
    const int v0 = 2 * v, v1 = (v == h - 1) ? in.height - 1 : 2 * v + 1;
    for (int u = 0; u < w; ++u) {
      const int u0 = 2 * u, u1 = (u == w - 1) ? in.width - 1 : 2 * u + 1;
      int sum = 0, count = 0;
      for (int vv = v0; vv <= v1; ++vv)
        for (int uu = u0; uu <= u1; ++uu) {
          sum += in.at(uu, vv);
          ++count;
        }
      out.at(u, v) = static_cast<std::uint8_t>((sum + count / 2) / count);
    }
  }
  return out;
}

GrayImage MakeWallTexture(int width, int height, double texels_per_m, std::uint64_t seed) {
  CWP_THROW_IF(width <= 0 || height <= 0, "wall texture: bad size ", width, "x", height);
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  const double wavelengths_m[] = {8.0, 4.0, 2.0, 1.0, 0.5, 0.25};
  const double amplitudes[] = {1.0, 0.8, 0.65, 0.5, 0.4, 0.3};
  std::vector<double> acc(static_cast<size_t>(width) * height, 0.0);
  for (int o = 0; o < 6; ++o) {
    const double s = std::max(1.0, wavelengths_m[o] * texels_per_m);  // lattice spacing [texel]
    const int gw = static_cast<int>(width / s) + 3, gh = static_cast<int>(height / s) + 3;
    std::vector<double> lattice(static_cast<size_t>(gw) * gh);
    for (double& x : lattice) x = uni(rng);
    for (int v = 0; v < height; ++v) {
      const double gy = v / s;
      const int iy = static_cast<int>(gy);
      double ty = gy - iy;
      ty = ty * ty * (3 - 2 * ty);
      for (int u = 0; u < width; ++u) {
        const double gx = u / s;
        const int ix = static_cast<int>(gx);
        double tx = gx - ix;
        tx = tx * tx * (3 - 2 * tx);
        const double* r0 = &lattice[static_cast<size_t>(iy) * gw + ix];
        const double* r1 = r0 + gw;
        const double a = r0[0] + tx * (r0[1] - r0[0]);
        const double b = r1[0] + tx * (r1[1] - r1[0]);
        acc[static_cast<size_t>(v) * width + u] += amplitudes[o] * (a + ty * (b - a));
      }
    }
  }
  // Large-scale gradient: the two halves of the wall differ in mean brightness.
  for (int v = 0; v < height; ++v)
    for (int u = 0; u < width; ++u)
      acc[static_cast<size_t>(v) * width + u] += 0.6 * (static_cast<double>(u) / width - 0.5) +
                                                 0.3 * (static_cast<double>(v) / height - 0.5);
  double mean = 0, sq = 0;
  for (double x : acc) mean += x;
  mean /= acc.size();
  for (double x : acc) sq += (x - mean) * (x - mean);
  const double sd = std::sqrt(sq / acc.size()) + 1e-12;
  GrayImage out(width, height);
  for (size_t i = 0; i < acc.size(); ++i) {
    const double g = 128.0 + 32.0 * (acc[i] - mean) / sd;
    out.pixels[i] = static_cast<std::uint8_t>(std::clamp(std::lround(g), 0L, 255L));
  }
  return out;
}

namespace {

// A textured rectangle on the wall plane with a pyramid of simulators.
struct TexturedPlane {
  Eigen::Isometry3d X_WO;  // ViSP object frame: x right, y down (as seen from +x_W), z into wall
  double width_m = 0, height_m = 0;
  std::vector<GrayImage> levels;
  std::vector<double> texel_m;  // texel spacing per level [m]
  std::vector<std::unique_ptr<vpImageSimulator>> sims;

  void Build(const GrayImage& texture, double w_m, double h_m, const Eigen::Vector3d& centre_W,
             bool bilinear, bool mipmap) {
    width_m = w_m;
    height_m = h_m;
    X_WO = Eigen::Isometry3d::Identity();
    X_WO.linear().col(0) = Eigen::Vector3d::UnitY();
    X_WO.linear().col(1) = -Eigen::Vector3d::UnitZ();
    X_WO.linear().col(2) = -Eigen::Vector3d::UnitX();
    X_WO.translation() = centre_W;
    levels.clear();
    levels.push_back(texture);
    while (mipmap && std::min(levels.back().width, levels.back().height) >= 8)
      levels.push_back(Downsample2x(levels.back()));
    texel_m.clear();
    for (const GrayImage& g : levels) texel_m.push_back(w_m / std::max(1, g.width - 1));
    InitSimulators(bilinear);
  }

  // One simulator per level, initialised from `levels`. ViSP 3.5's
  // vpImageSimulator copy constructor is unsafe (crashes later), so simulators
  // are never copied: a copy of the plane re-initialises its own.
  void InitSimulators(bool bilinear) {
    vpColVector X[4];
    for (auto& x : X) x.resize(3);
    X[0][0] = -width_m / 2;
    X[0][1] = -height_m / 2;
    X[0][2] = 0;
    X[1][0] = width_m / 2;
    X[1][1] = -height_m / 2;
    X[1][2] = 0;
    X[2][0] = width_m / 2;
    X[2][1] = height_m / 2;
    X[2][2] = 0;
    X[3][0] = -width_m / 2;
    X[3][1] = height_m / 2;
    X[3][2] = 0;
    sims.clear();
    for (const GrayImage& g : levels) {
      vpImage<unsigned char> I(static_cast<unsigned>(g.height), static_cast<unsigned>(g.width));
      std::memcpy(I.bitmap, g.pixels.data(), g.pixels.size());
      auto sim = std::make_unique<vpImageSimulator>(vpImageSimulator::GRAY_SCALED);
      sim->setInterpolationType(bilinear ? vpImageSimulator::BILINEAR_INTERPOLATION
                                         : vpImageSimulator::SIMPLE);
      sim->init(I, X);
      sims.push_back(std::move(sim));
    }
  }

  // Distance [m] from the camera centre to the nearest point of the rectangle.
  double NearestDistance(const Eigen::Vector3d& p_W) const {
    const Eigen::Vector3d p_O = X_WO.inverse() * p_W;
    const double x = std::clamp(p_O.x(), -width_m / 2, width_m / 2);
    const double y = std::clamp(p_O.y(), -height_m / 2, height_m / 2);
    return (p_O - Eigen::Vector3d(x, y, 0)).norm();
  }

  int Level(const Eigen::Isometry3d& X_WC, double f_px) const {
    const double footprint_m = NearestDistance(X_WC.translation()) / f_px;
    for (int l = static_cast<int>(levels.size()) - 1; l > 0; --l)
      if (texel_m[l] <= footprint_m) return l;
    return 0;
  }

  void Draw(const Eigen::Isometry3d& X_WC, double f_px, const vpCameraParameters& cam,
            vpImage<unsigned char>& I) {
    const Eigen::Isometry3d X_CO = X_WC.inverse() * X_WO;
    // ViSP 3.5 crashes (after printing "Empty triangle") when near-plane clipping
    // leaves nothing, i.e. when the whole rectangle is behind the camera: skip it.
    double max_depth = -1e300;
    for (double sx : {-0.5, 0.5})
      for (double sy : {-0.5, 0.5})
        max_depth =
            std::max(max_depth, (X_CO * Eigen::Vector3d(sx * width_m, sy * height_m, 0)).z());
    if (!(max_depth > 0.01)) return;
    vpHomogeneousMatrix cMo;
    for (int i = 0; i < 3; ++i) {
      for (int j = 0; j < 3; ++j) cMo[i][j] = X_CO.linear()(i, j);
      cMo[i][3] = X_CO.translation()(i);
    }
    vpImageSimulator& sim = *sims[Level(X_WC, f_px)];
    sim.setCameraPosition(cMo);
    sim.getImage(I, cam);
  }
};

}  // namespace

struct SceneRenderer::Impl {
  SceneOptions options;
  CameraIntrinsics k;
  double f_px = 0;
  double painting_height_m = 0;
  TexturedPlane wall, painting;
  vpCameraParameters cam;
  vpImage<unsigned char> frame;
  std::mutex mu;

  Impl() = default;
  Impl(const Impl& o)
      : options(o.options),
        k(o.k),
        f_px(o.f_px),
        painting_height_m(o.painting_height_m),
        cam(o.cam),
        frame(o.frame) {
    for (auto [dst, src] : {std::pair{&wall, &o.wall}, std::pair{&painting, &o.painting}}) {
      dst->X_WO = src->X_WO;
      dst->width_m = src->width_m;
      dst->height_m = src->height_m;
      dst->levels = src->levels;
      dst->texel_m = src->texel_m;
      dst->InitSimulators(options.bilinear);
    }
  }

  GrayImage Render(const Eigen::Isometry3d& X_WC) {
    std::lock_guard<std::mutex> lock(mu);
    std::fill(frame.bitmap, frame.bitmap + frame.getSize(), options.background_gray);
    // Both planes face +x_W; from behind they are culled anyway.
    if (X_WC.translation().x() > 0) {
      wall.Draw(X_WC, f_px, cam, frame);
      painting.Draw(X_WC, f_px, cam, frame);
    }
    GrayImage out(k.width, k.height);
    std::memcpy(out.pixels.data(), frame.bitmap, out.pixels.size());
    return out;
  }
};

SceneRenderer::SceneRenderer(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {}

SceneRenderer::SceneRenderer(const SceneOptions& options, const CameraIntrinsics& intrinsics)
    : impl_(std::make_shared<Impl>()) {
  options.Validate();
  intrinsics.Validate();
  Impl& m = *impl_;
  m.options = options;
  m.k = intrinsics;
  m.f_px = std::sqrt(intrinsics.fx * intrinsics.fy);
  GrayImage texture =
      options.texture_image.empty() ? ReadGrayImage(options.texture_path) : options.texture_image;
  CWP_THROW_IF(texture.width < 2 || texture.height < 2, "scene: image '", options.texture_path,
               "' is too small (", texture.width, "x", texture.height, ")");
  m.options.texture_image = GrayImage();  // the pyramid holds the pixels
  m.painting_height_m = options.painting_width_m * texture.height / texture.width;
  const int ww =
      std::max(2, static_cast<int>(std::lround(options.wall_width_m * options.wall_texels_per_m)));
  const int wh =
      std::max(2, static_cast<int>(std::lround(options.wall_height_m * options.wall_texels_per_m)));
  m.wall.Build(MakeWallTexture(ww, wh, options.wall_texels_per_m, options.wall_seed),
               options.wall_width_m, options.wall_height_m, options.painting_centre_W,
               options.bilinear, options.mipmap);
  m.painting.Build(texture, options.painting_width_m, m.painting_height_m,
                   options.painting_centre_W, options.bilinear, options.mipmap);
  m.cam = vpCameraParameters(intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy);
  m.frame.resize(static_cast<unsigned>(intrinsics.height), static_cast<unsigned>(intrinsics.width));
}

GrayImage SceneRenderer::Render(const Eigen::Isometry3d& X_WC) const { return impl_->Render(X_WC); }

RenderFn SceneRenderer::MakeRenderFn(const CameraMount& mount) const {
  std::shared_ptr<Impl> impl = impl_;
  return [impl, mount](const VehicleState& s) { return impl->Render(CameraPoseInWorld(s, mount)); };
}

SceneRenderer SceneRenderer::Clone() const { return SceneRenderer(std::make_shared<Impl>(*impl_)); }

const CameraIntrinsics& SceneRenderer::intrinsics() const { return impl_->k; }
const SceneOptions& SceneRenderer::options() const { return impl_->options; }
double SceneRenderer::painting_height_m() const { return impl_->painting_height_m; }
const GrayImage& SceneRenderer::painting_texture(int level) const {
  CWP_THROW_IF(level < 0 || level >= static_cast<int>(impl_->painting.levels.size()),
               "scene: no painting level ", level);
  return impl_->painting.levels[level];
}
const GrayImage& SceneRenderer::wall_texture(int level) const {
  CWP_THROW_IF(level < 0 || level >= static_cast<int>(impl_->wall.levels.size()),
               "scene: no wall level ", level);
  return impl_->wall.levels[level];
}
int SceneRenderer::num_painting_levels() const {
  return static_cast<int>(impl_->painting.levels.size());
}
int SceneRenderer::PaintingLevel(const Eigen::Isometry3d& X_WC) const {
  return impl_->painting.Level(X_WC, impl_->f_px);
}
int SceneRenderer::WallLevel(const Eigen::Isometry3d& X_WC) const {
  return impl_->wall.Level(X_WC, impl_->f_px);
}

}  // namespace cwp
