#pragma once
// Renders the visual-servoing scene: a planar painting hung on a large textured
// wall, seen by a pinhole camera (ViSP's vpImageSimulator underneath, hidden
// behind this ViSP-free header; compiles as C++17 and C++20).
//
// Scene geometry in W (see cwp/sim/scenario.h): the wall is the plane x_W = 0,
// facing +x_W; the painting is a rectangle on it centred at painting_centre_W,
// upright (its top edge towards +z_W), its width along y_W: a viewer at +x_W
// looking along -x_W sees the image unmirrored (image right = +y_W). The wall is
// centred on the painting. Both planes are single-sided: seen from behind
// (x_C,W < 0) nothing is drawn and the frame stays at background_gray.
//
// Texture mapping (ViSP's): the centres of the texture's corner texels sit at the
// painting's corners, so texel (i, j) of a W x H texture is at painting
// coordinates (j / (W - 1), i / (H - 1)) of its width / height.
//
// Anti-aliasing: each texture has a 2x box-filtered pyramid; each frame uses the
// finest level whose texels are no smaller than the pixel footprint at the
// plane's distance (so 1-2 texels per pixel), like a per-frame mipmap.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "cwp/core/image.h"
#include "cwp/render/camera.h"
#include "cwp/sim/vehicle.h"

namespace cwp {

/// The default scene image, assets/klimt.png (Klimt, "The Kiss"): the source tree's
/// while it exists, else <prefix>/share/cwp/assets/klimt.png of the installation.
std::string DefaultScenePath();

struct SceneOptions {
  /// The painting image (any file ReadGrayImage reads; colour -> gray).
  std::string texture_path = DefaultScenePath();
  /// If non-empty, used as the painting instead of reading texture_path.
  GrayImage texture_image;
  double painting_width_m = 1.8;  ///< [m]; the height follows the image aspect
  /// Painting centre in W [m] (on the wall plane x_W = 0).
  Eigen::Vector3d painting_centre_W{0.0, 0.0, 1.5};
  /// Wall extent [m], centred on the painting. 64 m x 40 m keeps the wall in view
  /// from every start of the simulation preset (box 4 x 22 x 8 m around r* =
  /// (12, 0, 5) m) with a 90 deg HFOV: half-width needed 11 + 14 * tan(45 deg) = 25 m.
  double wall_width_m = 64.0;
  double wall_height_m = 40.0;
  double wall_texels_per_m = 25.0;     ///< procedural wall texture resolution [1/m]
  std::uint64_t wall_seed = 1;         ///< seed of the wall's band-limited noise
  bool bilinear = true;                ///< bilinear texture sampling (else nearest)
  bool mipmap = true;                  ///< pick a pyramid level per frame
  std::uint8_t background_gray = 128;  ///< where neither plane is seen
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
};

/// Renders gray frames of the scene. Render() is thread-safe (calls are
/// serialised by a mutex; ViSP's simulator is not re-entrant); use Clone() for one
/// renderer per thread. Copies share state.
class SceneRenderer {
 public:
  /// Loads the painting (throws cwp::Error naming the file if it cannot be read),
  /// generates the wall texture, builds the pyramids.
  SceneRenderer(const SceneOptions& options, const CameraIntrinsics& intrinsics);

  /// The frame seen by a camera at pose X_WC (takes C to W; C: z optical axis,
  /// x right, y down), intrinsics().width x height() pixels.
  GrayImage Render(const Eigen::Isometry3d& X_WC) const;
  /// A RenderFn for the simulator: Render(CameraPoseInWorld(state, mount)). The
  /// function keeps the renderer's state alive (it may outlive this object).
  RenderFn MakeRenderFn(const CameraMount& mount) const;
  /// An independent renderer (own simulators, no shared mutex).
  SceneRenderer Clone() const;

  const CameraIntrinsics& intrinsics() const;
  const SceneOptions& options() const;
  double painting_height_m() const;
  /// Painting / wall texture at pyramid level `level` (0 = full resolution).
  const GrayImage& painting_texture(int level = 0) const;
  const GrayImage& wall_texture(int level = 0) const;
  int num_painting_levels() const;
  /// Pyramid levels Render() would use at this pose.
  int PaintingLevel(const Eigen::Isometry3d& X_WC) const;
  int WallLevel(const Eigen::Isometry3d& X_WC) const;

  struct Impl;

 private:
  explicit SceneRenderer(std::shared_ptr<Impl> impl);
  std::shared_ptr<Impl> impl_;
};

/// The procedural wall texture (band-limited value noise, 6 octaves from 8 m to
/// 0.25 m wavelength, plus a large-scale gradient so distant parts of the wall
/// differ), width x height texels, seeded. Mean ~128, std dev ~30.
GrayImage MakeWallTexture(int width, int height, double texels_per_m, std::uint64_t seed);

/// 2x box-filtered downsampling (odd trailing row/column folded in).
GrayImage Downsample2x(const GrayImage& in);

}  // namespace cwp
