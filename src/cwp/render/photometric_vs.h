#pragma once
// Baseline: photometric (direct) visual servoing after Collewet & Marchand
// (2011), with ViSP's vpFeatureLuminance. ViSP-free header;
// compiles as C++17 and C++20.
//
// Feature: the gray levels of the image (minus a border), s = I, desired
// s* = I* (the frame rendered at r*). The interaction matrix L (N x 6, ViSP's
// luminance interaction with the current image gradient and a constant depth Z =
// depth_m for every pixel, i.e. the painting plane assumed fronto-parallel) is
// cut to its first 3 columns L_v (translational velocity): the vehicle holds its
// heading (QuadrotorOptions::yaw_rad / KinematicVehicle, scenario yaw pi), so only
// the translation is controlled. Levenberg-Marquardt law, in C:
//   H = L_v' L_v,  v_C = -gain (H + mu diag(H))^-1 L_v' (I - I*)   [m/s]
// then v_W = R_WC v_C, each component saturated at +-v_max.
//
// Frame conversion: R_WC is taken from the observation's TRUE attitude
// (CameraPoseInWorld(true_state, mount).linear()). The camera mount is fixed and
// the heading is held, so this only uses the attitude (which an autopilot's IMU
// gives), never the position; the image alone drives the command. On the
// kinematic vehicle R_WC is constant.
#include <cstddef>  // cwp/core/image.h uses size_t

#include "cwp/core/image.h"
#include "cwp/evaluation/evaluation.h"
#include "cwp/render/camera.h"

namespace cwp {

struct PhotometricVsOptions {
  double gain = 1.0;     ///< lambda [1/s]
  double mu = 0.01;      ///< Levenberg-Marquardt damping (relative to diag(H)); 0 = Gauss-Newton
  double depth_m = 1.5;  ///< Z used in the interaction matrix: camera-painting distance at r* [m]
  double v_max = 0.5;    ///< per-axis saturation of the command in W [m/s]
  /// Pixels dropped at each image edge IN ADDITION to the 3 px that ViSP's 7-tap
  /// derivative filter needs (vpFeatureLuminance's border = 3 + border_px).
  int border_px = 2;
  /// Gaussian blur (std dev [px], cwp::GaussianBlur) applied to the desired and
  /// every current image before building the feature; 0 = none.
  double blur_sigma_px = 0.0;
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
};

/// Photometric VS controller factory. `desired` is the frame at r* (same size as
/// `intrinsics`, rendered with the same SceneRenderer and mount); each
/// observation's image must have that size too (else cwp::Error). The controllers
/// use the image and the true ATTITUDE only (see above). Each factory call gives
/// an independent controller (own ViSP feature), so runs may go in parallel.
ControllerFactory MakePhotometricVsController(const GrayImage& desired,
                                              const CameraIntrinsics& intrinsics,
                                              const CameraMount& mount,
                                              const PhotometricVsOptions& options = {});

}  // namespace cwp
