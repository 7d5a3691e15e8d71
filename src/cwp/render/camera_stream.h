#pragma once
// What a controller actually receives from a camera: the clean
// rendered frame passed through image perturbations, motion blur proportional
// to the camera's speed, frame drops and a fixed latency — the Tello's video
// link as a RenderFn. ViSP-free; C++17 and C++20.
//
// Model, for calls at non-decreasing times t = state.t [s]:
//  1. capture: the clean frame render(state) is perturbed (PerturbationOptions;
//     the motion-blur displacement is MotionBlurDisplacement of the camera's
//     velocity at `state` with depth measured along the optical axis to the wall
//     plane x_W = 0 of the scene, scaled by the exposure), with a seed derived
//     from (seed, capture index) so noise and patches change every frame;
//  2. drop: with probability frame_drop_probability the capture is lost (the
//     first capture of a run never is), so the previous frame is delivered again;
//  3. latency: the delivered frame is the newest surviving capture taken at or
//     before t - latency_s; before the first such capture exists, the first
//     capture is delivered.
// A stream is stateful (a ring of captures); make one per closed-loop run.
#include <cstdint>
#include <memory>

#include "cwp/render/camera.h"
#include "cwp/render/perturbation.h"
#include "cwp/sim/vehicle.h"

namespace cwp {

struct CameraStreamOptions {
  PerturbationOptions perturbation;     ///< per-frame image perturbations
  double frame_drop_probability = 0.0;  ///< in [0, 1)
  double latency_s = 0.0;               ///< capture-to-delivery delay [s], >= 0
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
  /// True when the stream delivers the clean frame unchanged.
  bool IsIdentity() const;
  /// An assumed Tello EDU video link (not measured here; no drone was
  /// available): 0.15 s capture-to-decoder latency (users report 0.1-0.3 s over
  /// Wi-Fi), 3% of frames lost, 8 ms exposure (motion blur at speed), sensor
  /// noise of std 2 gray levels. Use as a stress setting, not as a calibration.
  static CameraStreamOptions TelloLink();
};
/// The declaration of every field: the perturbation's and the link's, all keys
/// of a config's "camera.stream" object (core/options_table.h).
const OptionsTable<CameraStreamOptions>& CameraStreamOptionsTable();

/// Statistics of one stream (for reports and tests).
struct CameraStreamStats {
  long captures = 0;  ///< frames captured (calls)
  long dropped = 0;   ///< captures lost
  long stale = 0;     ///< calls that delivered a frame older than the newest capture
};

/// A RenderFn implementing the model above on top of `clean` (which renders the
/// unperturbed frame of a state). `intrinsics` and `mount` must be those of
/// `clean`'s camera (for the motion-blur displacement). `stats`, if given, is
/// updated on every call. The function is not thread-safe; one per run.
RenderFn MakeCameraStream(RenderFn clean, const CameraIntrinsics& intrinsics,
                          const CameraMount& mount, const CameraStreamOptions& options,
                          std::uint64_t seed, std::shared_ptr<CameraStreamStats> stats = nullptr);

/// Depth [m] of the wall plane x_W = 0 along the optical axis of a camera at X_WC;
/// `fallback_m` when the axis does not point at the wall (or is nearly parallel).
double WallDepthAlongAxis(const Eigen::Isometry3d& X_WC, double fallback_m = 1.0);

}  // namespace cwp
