#pragma once
// Pinhole camera model and its rigid mount on the multicopter.
//
// Camera frame C (computer-vision convention, as in ViSP): z_C along the optical
// axis, x_C right, y_C down in the image. Pixel (u, v): u along x_C (columns),
// v along y_C (rows); INTEGER coordinates are pixel CENTRES (ViSP's convention),
// so a centred principal point is ((width - 1) / 2, (height - 1) / 2).
// No lens distortion.
//
// Body frame B is FLU (x forward, y left, z up), world W is z-up (see
// cwp/sim/vehicle.h). NOTE: the simulator holds yaw at 0, i.e. x_B = +x_W, while
// the painting hangs on x_W = 0 facing +x_W, so a front-facing camera on a
// vehicle at x_W > 0 looks AWAY from the painting; use CameraMount::yaw_rad = pi
// (or a vehicle yaw of pi) to look at it.
//
// This header is ViSP-free and compiles as C++17 and C++20.
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cwp/sim/vehicle.h"

namespace cwp {

/// Pinhole intrinsics, no distortion. Focal lengths and principal point in pixels.
struct CameraIntrinsics {
  int width = 0;    ///< [px]
  int height = 0;   ///< [px]
  double fx = 0.0;  ///< [px]
  double fy = 0.0;  ///< [px]
  double cx = 0.0;  ///< principal point column [px], pixel-centre convention
  double cy = 0.0;  ///< principal point row [px]

  /// The paper's simulated camera: 720x405 at 30 fps. The paper gives no field of
  /// view; we choose a 90 deg HORIZONTAL FOV (fx = fy = 360 px, VFOV 58.7 deg),
  /// which keeps the painting in view from the simulation box's far corners.
  static CameraIntrinsics PaperSim();
  /// Tello EDU video stream, 960x720, from DJI's 82.6 deg DIAGONAL FOV figure:
  /// fx = fy = 600 / tan(41.3 deg) = 683.0 px (HFOV 70.2 deg, VFOV 55.6 deg).
  static CameraIntrinsics TelloEdu();
  /// Tello EDU 960x720 from the community calibration (clydemcqueen/tello_ros
  /// camera_info.yaml): fx = 921.17, fy = 919.02, cx = 459.90, cy = 351.24, i.e.
  /// a 66.2 deg diagonal FOV — the stream appears cropped relative to the 82.6 deg
  /// stills. Distortion (plumb_bob, small) is ignored. Calibrate a real EDU.
  static CameraIntrinsics TelloEduCalibrated();
  /// The same field of view at a new resolution (w x h [px]): focal lengths scale
  /// with w / width and h / height, the principal point keeps its relative place.
  /// The learning resolution is Scaled(64, 48) of a 4:3 camera (the default,
  /// kLearningWidth x kLearningHeight).
  CameraIntrinsics Scaled(int w, int h) const;
  /// The learning resolution: 64x48 (a 4:3 image; for the 16:9 PaperSim use 64x36).
  static constexpr int kLearningWidth = 64;
  static constexpr int kLearningHeight = 48;

  /// Horizontal / vertical field of view [rad] (through the pixel-edge extents).
  double HorizontalFov() const;
  double VerticalFov() const;
  /// Throws cwp::Error unless the sizes and focal lengths are positive and finite.
  void Validate() const;

  /// Normalized image coordinates (x/z, y/z) of pixel (u, v) [px].
  Eigen::Vector2d PixelToNormalized(const Eigen::Vector2d& uv) const;
  /// Pixel (u, v) [px] of normalized coordinates (x/z, y/z).
  Eigen::Vector2d NormalizedToPixel(const Eigen::Vector2d& xy) const;
  /// Pixel (u, v) [px] of a point p_C [m] in C; requires p_C.z() > 0.
  Eigen::Vector2d Project(const Eigen::Vector3d& p_C) const;
  /// Unit ray direction in C through pixel (u, v).
  Eigen::Vector3d UnprojectRay(const Eigen::Vector2d& uv) const;
  /// The point in C [m] at pixel (u, v) whose z_C (depth along the optical axis) is
  /// `depth_m` [m].
  Eigen::Vector3d Unproject(const Eigen::Vector2d& uv, double depth_m) const;
};

/// Rigid camera mount: the camera pose in the body, X_BC (takes C to B).
struct CameraMount {
  Eigen::Vector3d p_BC = Eigen::Vector3d::Zero();  ///< camera centre in B [m]
  /// Downward tilt of the optical axis from x_B [rad] (rotation about +y_B, so a
  /// positive value points the camera at the ground).
  double pitch_down_rad = 0.0;
  /// Rotation of the mount about +z_B [rad], applied after the pitch: 0 = front
  /// facing (optical axis along x_B), pi = rear facing (along -x_B).
  double yaw_rad = 0.0;

  /// X_BC: columns of the rotation are x_C, y_C, z_C expressed in B. At zero
  /// pitch and yaw, z_C = x_B, x_C = -y_B, y_C = -z_B.
  Eigen::Isometry3d X_BC() const;
};

/// Camera pose in the world, X_WC = X_WB * X_BC (takes C to W), where X_WB comes
/// from state.p_WB [m] and state.q_WB.
Eigen::Isometry3d CameraPoseInWorld(const VehicleState& state, const CameraMount& mount);

}  // namespace cwp
