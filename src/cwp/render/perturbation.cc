#include "cwp/render/perturbation.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "cwp/core/error.h"
#include "cwp/core/hash.h"

namespace cwp {
namespace {
std::uint8_t Clamp8(double g) {
  return static_cast<std::uint8_t>(std::clamp(std::lround(g), 0L, 255L));
}
// One 1-D convolution pass with a symmetric kernel, edges clamped.
GrayImage Convolve1D(const GrayImage& in, const std::vector<double>& kernel, bool horizontal) {
  const int r = static_cast<int>(kernel.size() / 2);
  GrayImage out(in.width, in.height);
  for (int v = 0; v < in.height; ++v)
    for (int u = 0; u < in.width; ++u) {
      double s = 0;
      for (int i = -r; i <= r; ++i) {
        const int uu = horizontal ? std::clamp(u + i, 0, in.width - 1) : u;
        const int vv = horizontal ? v : std::clamp(v + i, 0, in.height - 1);
        s += kernel[i + r] * in.at(uu, vv);
      }
      out.at(u, v) = Clamp8(s);
    }
  return out;
}
double SampleBilinear(const GrayImage& in, double u, double v) {
  u = std::clamp(u, 0.0, in.width - 1.0);
  v = std::clamp(v, 0.0, in.height - 1.0);
  const int u0 = std::min(static_cast<int>(u), in.width - 1),
            v0 = std::min(static_cast<int>(v), in.height - 1);
  const int u1 = std::min(u0 + 1, in.width - 1), v1 = std::min(v0 + 1, in.height - 1);
  const double a = u - u0, b = v - v0;
  return (1 - b) * ((1 - a) * in.at(u0, v0) + a * in.at(u1, v0)) +
         b * ((1 - a) * in.at(u0, v1) + a * in.at(u1, v1));
}
}  // namespace

GrayImage AdjustBrightnessContrast(const GrayImage& in, double brightness, double contrast) {
  GrayImage out = in;
  for (auto& p : out.pixels) p = Clamp8(contrast * (p - 128.0) + 128.0 + brightness);
  return out;
}

GrayImage AddGaussianNoise(const GrayImage& in, double sigma, std::uint64_t seed) {
  CWP_THROW_IF(!(sigma >= 0), "perturbation: noise sigma must be >= 0, got ", sigma);
  if (sigma == 0) return in;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> n(0.0, sigma);
  GrayImage out = in;
  for (auto& p : out.pixels) p = Clamp8(p + n(rng));
  return out;
}

GrayImage BoxBlur(const GrayImage& in, int radius) {
  CWP_THROW_IF(radius < 0, "perturbation: box blur radius must be >= 0, got ", radius);
  if (radius == 0) return in;
  const std::vector<double> k(2 * radius + 1, 1.0 / (2 * radius + 1));
  return Convolve1D(Convolve1D(in, k, true), k, false);
}

GrayImage GaussianBlur(const GrayImage& in, double sigma) {
  if (!(sigma > 0)) return in;
  const int r = static_cast<int>(std::ceil(3 * sigma));
  std::vector<double> k(2 * r + 1);
  double s = 0;
  for (int i = -r; i <= r; ++i) s += k[i + r] = std::exp(-0.5 * i * i / (sigma * sigma));
  for (double& x : k) x /= s;
  return Convolve1D(Convolve1D(in, k, true), k, false);
}

GrayImage AddOccludingPatches(const GrayImage& in, int count, double min_frac, double max_frac,
                              std::uint64_t seed) {
  CWP_THROW_IF(count < 0, "perturbation: patch count must be >= 0, got ", count);
  CWP_THROW_IF(!(0 < min_frac && min_frac <= max_frac && max_frac <= 1),
               "perturbation: need 0 < patch_min_frac <= patch_max_frac <= 1, got ", min_frac, ", ",
               max_frac);
  GrayImage out = in;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> frac(min_frac, max_frac), pos(0.0, 1.0);
  std::uniform_int_distribution<int> gray(0, 255);
  for (int c = 0; c < count; ++c) {
    const int w = std::max(1, static_cast<int>(std::lround(frac(rng) * in.width)));
    const int h = std::max(1, static_cast<int>(std::lround(frac(rng) * in.height)));
    const int u0 = static_cast<int>(pos(rng) * in.width) - w / 2;
    const int v0 = static_cast<int>(pos(rng) * in.height) - h / 2;
    const auto g = static_cast<std::uint8_t>(gray(rng));
    for (int v = std::max(0, v0); v < std::min(in.height, v0 + h); ++v)
      for (int u = std::max(0, u0); u < std::min(in.width, u0 + w); ++u) out.at(u, v) = g;
  }
  return out;
}

GrayImage MotionBlur(const GrayImage& in, const Eigen::Vector2d& d) {
  const double len = d.norm();
  if (!(len >= 0.5)) return in;
  const int n = std::max(2, static_cast<int>(std::ceil(len)) + 1);
  GrayImage out(in.width, in.height);
  for (int v = 0; v < in.height; ++v)
    for (int u = 0; u < in.width; ++u) {
      double s = 0;
      for (int i = 0; i < n; ++i) {
        const double t = static_cast<double>(i) / (n - 1) - 0.5;
        s += SampleBilinear(in, u + t * d.x(), v + t * d.y());
      }
      out.at(u, v) = Clamp8(s / n);
    }
  return out;
}

Eigen::Vector2d MotionBlurDisplacement(const CameraIntrinsics& k, const Eigen::Isometry3d& X_WC,
                                       const Eigen::Vector3d& v_W, const Eigen::Vector3d& w_C,
                                       double depth_m, double exposure_s) {
  CWP_THROW_IF(!(depth_m > 0), "perturbation: depth must be > 0, got ", depth_m);
  const Eigen::Vector3d v_C = X_WC.linear().transpose() * v_W;
  return exposure_s * Eigen::Vector2d(k.fx * (-v_C.x() / depth_m - w_C.y()),
                                      k.fy * (-v_C.y() / depth_m + w_C.x()));
}

const OptionsTable<PerturbationOptions>& PerturbationOptionsTable() {
  static const OptionsTable<PerturbationOptions> t = [] {
    using O = PerturbationOptions;
    constexpr double kInf = std::numeric_limits<double>::infinity();
    const JsonRange non_negative = JsonRange::ClosedOpen(0, kInf);
    OptionsTable<O> t("perturbation");
    t.Field("brightness", &O::brightness, "offset added to every pixel [gray levels]");
    t.Field("contrast", &O::contrast, "gain about mid-gray", non_negative);
    t.Field("noise_sigma", &O::noise_sigma, "std of Gaussian pixel noise [gray levels]",
            non_negative);
    t.Field("blur_sigma", &O::blur_sigma, "Gaussian blur [px]", non_negative);
    t.Field("box_blur_radius", &O::box_blur_radius, "box blur [px]", non_negative);
    t.Field("num_patches", &O::num_patches, "occluding patches per frame", non_negative);
    t.Field("patch_min_frac", &O::patch_min_frac, "smallest patch side, fraction of the image",
            JsonRange::OpenClosed(0, 1));
    t.Field("patch_max_frac", &O::patch_max_frac, "largest patch side, fraction of the image",
            JsonRange::OpenClosed(0, 1));
    t.Field("motion_blur_exposure_s", &O::motion_blur_exposure_s,
            "exposure over which the image moves with the camera [s]", non_negative);
    return t;
  }();
  return t;
}

void PerturbationOptions::Validate() const {
  PerturbationOptionsTable().Check(*this);
  CWP_THROW_IF(!(patch_min_frac <= patch_max_frac),
               "perturbation: need patch_min_frac <= patch_max_frac, got ", patch_min_frac, " > ",
               patch_max_frac);
}

GrayImage Perturb(const GrayImage& in, const PerturbationOptions& o, std::uint64_t seed,
                  const Eigen::Vector2d& motion_px_per_s) {
  o.Validate();
  GrayImage img = in;
  if (o.motion_blur_exposure_s > 0)
    img = MotionBlur(img, o.motion_blur_exposure_s * motion_px_per_s);
  if (o.blur_sigma > 0) img = GaussianBlur(img, o.blur_sigma);
  if (o.box_blur_radius > 0) img = BoxBlur(img, o.box_blur_radius);
  if (o.brightness != 0 || o.contrast != 1)
    img = AdjustBrightnessContrast(img, o.brightness, o.contrast);
  if (o.num_patches > 0)
    img = AddOccludingPatches(img, o.num_patches, o.patch_min_frac, o.patch_max_frac,
                              MixSeed(seed, 1));
  if (o.noise_sigma > 0) img = AddGaussianNoise(img, o.noise_sigma, MixSeed(seed, 2));
  return img;
}

}  // namespace cwp
