#pragma once
// Image perturbations for robustness: brightness/contrast,
// Gaussian noise, box/Gaussian blur, occluding patches, motion blur. Every random
// perturbation draws from a std::mt19937_64 seeded explicitly, so a (frame, seed)
// pair always gives the same output. ViSP-free; C++17 and C++20.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>

#include "cwp/core/image.h"
#include "cwp/core/options_table.h"
#include "cwp/render/camera.h"

namespace cwp {

/// out = clamp(contrast * (in - 128) + 128 + brightness), rounded. brightness in
/// gray levels, contrast a gain (1 = unchanged).
GrayImage AdjustBrightnessContrast(const GrayImage& in, double brightness, double contrast);
/// Adds i.i.d. N(0, sigma^2) noise [gray levels] per pixel, clamped; seeded.
GrayImage AddGaussianNoise(const GrayImage& in, double sigma, std::uint64_t seed);
/// Mean over a (2 radius + 1)^2 window [px], edges clamped. radius 0 = copy.
GrayImage BoxBlur(const GrayImage& in, int radius);
/// Separable Gaussian blur with std dev sigma [px] (kernel radius ceil(3 sigma)),
/// edges clamped. sigma <= 0 = copy.
GrayImage GaussianBlur(const GrayImage& in, double sigma);
/// Draws `count` axis-aligned rectangles of uniform random gray, each side a
/// uniform fraction in [min_frac, max_frac] of the image side, at uniform random
/// places (may overlap and leave the frame); seeded.
GrayImage AddOccludingPatches(const GrayImage& in, int count, double min_frac, double max_frac,
                              std::uint64_t seed);
/// Linear motion blur: the mean of the image sampled (bilinear, edges clamped) at
/// n = max(2, ceil(|d|) + 1) evenly spaced offsets along the segment from -d/2 to
/// +d/2, d = displacement_px [px] (image u right, v down). |d| < 0.5 px = copy.
GrayImage MotionBlur(const GrayImage& in, const Eigen::Vector2d& displacement_px);

/// The image-plane displacement [px] of the image centre during an exposure of
/// `exposure_s` [s] for a camera moving with linear velocity v_W [m/s] (in W) and
/// angular velocity w_C [rad/s] (in C), looking at a plane at depth `depth_m` [m]
/// along the optical axis: d = exposure * (fx (-v_x/Z - w_y), fy (-v_y/Z + w_x)),
/// (v in C), the point-feature interaction matrix at x = y = 0. Proportional to
/// speed, as the Tello's rolling, auto-exposed video shows at speed.
Eigen::Vector2d MotionBlurDisplacement(const CameraIntrinsics& k, const Eigen::Isometry3d& X_WC,
                                       const Eigen::Vector3d& v_W, const Eigen::Vector3d& w_C,
                                       double depth_m, double exposure_s);

/// All perturbations, applied in the order: motion blur, Gaussian blur, box blur,
/// brightness/contrast, occluding patches, noise. Zero / identity values disable
/// each one (the default is the identity).
struct PerturbationOptions {
  double brightness = 0.0;   ///< [gray levels]
  double contrast = 1.0;     ///< gain
  double noise_sigma = 0.0;  ///< [gray levels]
  double blur_sigma = 0.0;   ///< Gaussian blur [px]
  int box_blur_radius = 0;   ///< [px]
  int num_patches = 0;
  double patch_min_frac = 0.1;
  double patch_max_frac = 0.3;
  /// Motion blur scale: the blur displacement is motion_px (a per-frame input,
  /// e.g. MotionBlurDisplacement with exposure 1 s) times this exposure [s].
  double motion_blur_exposure_s = 0.0;
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
};
/// The declaration of every field (the keys of a config's "camera.stream"
/// object, core/options_table.h); PerturbationOptions::Validate checks them.
const OptionsTable<PerturbationOptions>& PerturbationOptionsTable();

/// Applies `o` to `in`. `motion_px_per_s` [px/s] is the image-centre velocity
/// (see MotionBlurDisplacement with exposure_s = 1). Seeded: the noise and the
/// patches use independent streams derived from `seed`.
GrayImage Perturb(const GrayImage& in, const PerturbationOptions& o, std::uint64_t seed,
                  const Eigen::Vector2d& motion_px_per_s = Eigen::Vector2d::Zero());

}  // namespace cwp
