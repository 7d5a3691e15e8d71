#include "cwp/render/camera_stream.h"

#include <cmath>
#include <deque>
#include <limits>
#include <random>
#include <utility>

#include "cwp/core/error.h"
#include "cwp/core/hash.h"

namespace cwp {

const OptionsTable<CameraStreamOptions>& CameraStreamOptionsTable() {
  static const OptionsTable<CameraStreamOptions> t = [] {
    OptionsTable<CameraStreamOptions> t("camera stream");
    t.Field("latency_s", &CameraStreamOptions::latency_s, "capture-to-delivery delay [s]",
            JsonRange::ClosedOpen(0, std::numeric_limits<double>::infinity()));
    t.Field("frame_drop_probability", &CameraStreamOptions::frame_drop_probability,
            "probability that a capture is lost", JsonRange::ClosedOpen(0, 1));
    t.Inline(&CameraStreamOptions::perturbation, PerturbationOptionsTable());
    return t;
  }();
  return t;
}

void CameraStreamOptions::Validate() const {
  CameraStreamOptionsTable().Check(*this);
  perturbation.Validate();
}

bool CameraStreamOptions::IsIdentity() const {
  const PerturbationOptions& p = perturbation;
  const PerturbationOptions id;
  return frame_drop_probability == 0 && latency_s == 0 && p.brightness == id.brightness &&
         p.contrast == id.contrast && p.noise_sigma == 0 && p.blur_sigma == 0 &&
         p.box_blur_radius == 0 && p.num_patches == 0 && p.motion_blur_exposure_s == 0;
}

CameraStreamOptions CameraStreamOptions::TelloLink() {
  CameraStreamOptions o;
  o.latency_s = 0.15;
  o.frame_drop_probability = 0.03;
  o.perturbation.motion_blur_exposure_s = 0.008;
  o.perturbation.noise_sigma = 2.0;
  return o;
}

double WallDepthAlongAxis(const Eigen::Isometry3d& X_WC, double fallback_m) {
  const Eigen::Vector3d axis_W = X_WC.linear().col(2);
  const double x = X_WC.translation().x();
  // Point on the axis: p + s axis; on the wall when x + s axis.x = 0.
  if (axis_W.x() > -0.05 || x <= 0.0) return fallback_m;
  return x / -axis_W.x();
}

RenderFn MakeCameraStream(RenderFn clean, const CameraIntrinsics& intrinsics,
                          const CameraMount& mount, const CameraStreamOptions& options,
                          std::uint64_t seed, std::shared_ptr<CameraStreamStats> stats) {
  options.Validate();
  CWP_THROW_IF(!clean, "camera stream: empty renderer");
  if (!stats) stats = std::make_shared<CameraStreamStats>();
  struct Capture {
    double t;
    GrayImage image;
  };
  struct State {
    std::deque<Capture> ring;  // surviving captures, oldest first
    std::mt19937_64 drop_rng;
    double last_t = -INFINITY;
  };
  auto st = std::make_shared<State>();
  st->drop_rng.seed(MixSeed(seed, 0xD809));
  return [clean = std::move(clean), intrinsics, mount, options, seed, stats,
          st](const VehicleState& s) -> GrayImage {
    CWP_THROW_IF(s.t < st->last_t, "camera stream: time went backwards (", s.t, " s after ",
                 st->last_t, " s); make one stream per run");
    st->last_t = s.t;
    const long index = stats->captures++;
    Eigen::Vector2d motion = Eigen::Vector2d::Zero();
    const Eigen::Isometry3d X_WC = CameraPoseInWorld(s, mount);
    if (options.perturbation.motion_blur_exposure_s > 0) {
      const Eigen::Matrix3d R_WB = s.q_WB.toRotationMatrix();
      const Eigen::Matrix3d R_CW = X_WC.linear().transpose();
      const Eigen::Vector3d w_C = R_CW * (R_WB * s.w_B);
      motion =
          MotionBlurDisplacement(intrinsics, X_WC, s.v_WB, w_C, WallDepthAlongAxis(X_WC, 1.0), 1.0);
    }
    const bool dropped = index > 0 && std::uniform_real_distribution<double>(
                                          0.0, 1.0)(st->drop_rng) < options.frame_drop_probability;
    if (dropped) {
      ++stats->dropped;
    } else {
      GrayImage frame = clean(s);
      if (!options.IsIdentity())
        frame = Perturb(frame, options.perturbation,
                        MixSeed(seed, static_cast<std::uint64_t>(index)), motion);
      st->ring.push_back({s.t, std::move(frame)});
    }
    // Deliver the newest capture taken at or before t - latency (the first one
    // until such a capture exists); older captures are no longer needed.
    const double due = s.t - options.latency_s + 1e-9;
    while (st->ring.size() > 1 && st->ring[1].t <= due) st->ring.pop_front();
    const Capture& out = st->ring.front();
    if (dropped || out.t < s.t - 1e-9) ++stats->stale;
    return out.image;
  };
}

}  // namespace cwp
