#include "cwp/render/camera.h"

#include <cmath>

#include "cwp/core/error.h"

namespace cwp {
namespace {
CameraIntrinsics Centred(int w, int h, double fx, double fy) {
  CameraIntrinsics k;
  k.width = w;
  k.height = h;
  k.fx = fx;
  k.fy = fy;
  k.cx = 0.5 * (w - 1);
  k.cy = 0.5 * (h - 1);
  return k;
}
constexpr double kPi = 3.14159265358979323846;
}  // namespace

CameraIntrinsics CameraIntrinsics::PaperSim() {
  const double f = 0.5 * 720 / std::tan(0.5 * 90.0 * kPi / 180.0);  // 360 px
  return Centred(720, 405, f, f);
}

CameraIntrinsics CameraIntrinsics::TelloEdu() {
  const double half_diag = 0.5 * std::hypot(960.0, 720.0);  // 600 px
  const double f = half_diag / std::tan(0.5 * 82.6 * kPi / 180.0);
  return Centred(960, 720, f, f);
}

CameraIntrinsics CameraIntrinsics::TelloEduCalibrated() {
  CameraIntrinsics k;
  k.width = 960;
  k.height = 720;
  k.fx = 921.170702;
  k.fy = 919.018377;
  k.cx = 459.904354;
  k.cy = 351.238301;
  return k;
}

CameraIntrinsics CameraIntrinsics::Scaled(int w, int h) const {
  Validate();
  CWP_THROW_IF(w <= 0 || h <= 0, "camera: scaled size must be positive, got ", w, "x", h);
  const double sx = static_cast<double>(w) / width, sy = static_cast<double>(h) / height;
  CameraIntrinsics k;
  k.width = w;
  k.height = h;
  k.fx = fx * sx;
  k.fy = fy * sy;
  // Pixel-centre convention: the image edge -0.5 maps to -0.5.
  k.cx = (cx + 0.5) * sx - 0.5;
  k.cy = (cy + 0.5) * sy - 0.5;
  return k;
}

double CameraIntrinsics::HorizontalFov() const {
  return std::atan((cx + 0.5) / fx) + std::atan((width - 0.5 - cx) / fx);
}
double CameraIntrinsics::VerticalFov() const {
  return std::atan((cy + 0.5) / fy) + std::atan((height - 0.5 - cy) / fy);
}

void CameraIntrinsics::Validate() const {
  CWP_THROW_IF(width <= 0 || height <= 0, "camera: size must be positive, got ", width, "x",
               height);
  CWP_THROW_IF(!(fx > 0 && fy > 0 && std::isfinite(fx) && std::isfinite(fy)),
               "camera: focal lengths must be positive, got fx=", fx, " fy=", fy);
  CWP_THROW_IF(!(std::isfinite(cx) && std::isfinite(cy)), "camera: non-finite principal point");
}

Eigen::Vector2d CameraIntrinsics::PixelToNormalized(const Eigen::Vector2d& uv) const {
  return {(uv.x() - cx) / fx, (uv.y() - cy) / fy};
}
Eigen::Vector2d CameraIntrinsics::NormalizedToPixel(const Eigen::Vector2d& xy) const {
  return {fx * xy.x() + cx, fy * xy.y() + cy};
}
Eigen::Vector2d CameraIntrinsics::Project(const Eigen::Vector3d& p_C) const {
  CWP_DEBUG_ASSERT(p_C.z() > 0);
  return NormalizedToPixel({p_C.x() / p_C.z(), p_C.y() / p_C.z()});
}
Eigen::Vector3d CameraIntrinsics::UnprojectRay(const Eigen::Vector2d& uv) const {
  const Eigen::Vector2d xy = PixelToNormalized(uv);
  return Eigen::Vector3d(xy.x(), xy.y(), 1.0).normalized();
}
Eigen::Vector3d CameraIntrinsics::Unproject(const Eigen::Vector2d& uv, double depth_m) const {
  const Eigen::Vector2d xy = PixelToNormalized(uv);
  return {xy.x() * depth_m, xy.y() * depth_m, depth_m};
}

Eigen::Isometry3d CameraMount::X_BC() const {
  Eigen::Matrix3d R0;  // columns x_C, y_C, z_C in B
  R0.col(0) = -Eigen::Vector3d::UnitY();
  R0.col(1) = -Eigen::Vector3d::UnitZ();
  R0.col(2) = Eigen::Vector3d::UnitX();
  const Eigen::Matrix3d R =
      Eigen::AngleAxisd(yaw_rad, Eigen::Vector3d::UnitZ()).toRotationMatrix() *
      Eigen::AngleAxisd(pitch_down_rad, Eigen::Vector3d::UnitY()).toRotationMatrix() * R0;
  Eigen::Isometry3d X = Eigen::Isometry3d::Identity();
  X.linear() = R;
  X.translation() = p_BC;
  return X;
}

Eigen::Isometry3d CameraPoseInWorld(const VehicleState& state, const CameraMount& mount) {
  Eigen::Isometry3d X_WB = Eigen::Isometry3d::Identity();
  X_WB.linear() = state.q_WB.normalized().toRotationMatrix();
  X_WB.translation() = state.p_WB;
  return X_WB * mount.X_BC();
}

}  // namespace cwp
