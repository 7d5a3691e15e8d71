#include "cwp/flightdata/collect.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

#include "cwp/core/error.h"
#include "cwp/core/hash.h"
#include "cwp/core/json_strict.h"
#include "cwp/sim/sim_json.h"

namespace cwp {
namespace {

using json = nlohmann::json;

std::uint64_t TrajectorySeed(std::uint64_t seed, int index, std::uint64_t stream) {
  return SplitMix64(SplitMix64(seed ^ (stream * 0x632be59bd9b4e019ull)) +
                    static_cast<std::uint64_t>(index));
}

}  // namespace

void CollectOptions::Validate() const {
  CollectOptionsTable().Check(*this);  // every field's range and choices
  scenario.Validate();                 // the box against the wall, the grid against num_starts
  if (vehicle == "quadrotor") quadrotor.Validate();  // thrust to lift the airframe
}

const OptionsTable<CollectOptions>& CollectOptionsTable() {
  static const OptionsTable<CollectOptions> t = [] {
    constexpr double kInf = std::numeric_limits<double>::infinity();
    OptionsTable<CollectOptions> t("collect");
    t.Sub("scenario", &CollectOptions::scenario, ScenarioOptionsTable(),
          "where the flights start and end");
    t.Sub("pbvs", &CollectOptions::pbvs, PbvsOptionsTable(), "the logging controller c_0");
    t.Choice("vehicle", &CollectOptions::vehicle, {"quadrotor", "kinematic"},
             "the simulated vehicle (kinematic: p_dot = v_cmd)");
    t.Sub("quadrotor", &CollectOptions::quadrotor, QuadrotorParamsTable(), "the airframe");
    t.Sub("quadrotor_options", &CollectOptions::quadrotor_options, QuadrotorOptionsTable(),
          "the autopilot and the disturbances");
    t.Field("camera_rate_hz", &CollectOptions::camera_rate_hz, "frames recorded per second [Hz]",
            JsonRange::OpenClosed(0, 1000));
    t.Field("max_duration_s", &CollectOptions::max_duration_s, "per trajectory [s]",
            JsonRange::OpenClosed(0, 3600));
    t.Field("converge_radius_m", &CollectOptions::converge_radius_m,
            "a flight ends once within this of r* [m]", JsonRange::Open(0, kInf));
    t.Field("converge_hold_s", &CollectOptions::converge_hold_s, "... for this long [s]",
            JsonRange::ClosedOpen(0, kInf));
    t.Field("exploration_noise", &CollectOptions::exploration_noise,
            "command noise std relative to pbvs.v_max (or to |PBVS command|)",
            JsonRange::Closed(0, 10));
    t.Choice("exploration", &CollectOptions::exploration, {"white", "held"},
             "noise per frame, or held for exploration_hold_s");
    t.Field("exploration_hold_s", &CollectOptions::exploration_hold_s,
            "time a held noise value is held [s]", JsonRange::OpenClosed(0, 60));
    t.Field("exploration_relative", &CollectOptions::exploration_relative,
            "noise relative to |PBVS command| instead of v_max");
    t.Field("seed", &CollectOptions::seed, "seed of the exploration and the vehicle");
    return t;
  }();
  return t;
}

json CollectOptionsToJson(const CollectOptions& o) { return CollectOptionsTable().Write(o); }

CollectOptions CollectOptionsFromJson(const json& j) {
  const CollectOptions o = CollectOptionsTable().Read(j, "collect config", "collect");
  o.Validate();
  return o;
}

std::unique_ptr<Vehicle> MakeCollectVehicle(const CollectOptions& options, int index) {
  // The vehicle faces the painting (the camera looks at it).
  return MakeVehicle(options.vehicle, options.quadrotor, options.quadrotor_options,
                     kFacingPaintingYaw,
                     TrajectorySeed(options.seed ^ options.quadrotor_options.seed, index, 2));
}

CollectSummary Collect(const CollectOptions& options, const RenderFn& render,
                       FlightDatasetWriter& out, const CollectProgressFn& progress,
                       const nlohmann::json& render_config) {
  CollectCameraFactory camera;
  if (render)
    camera = [render](int) -> CollectCameraFn {
      return [render](const VehicleState& s) { return CollectFrames{render(s), {}}; };
    };
  return CollectWithCameras(options, camera, out, progress, render_config);
}

// Long: the collection loop (per start: vehicle, camera, PBVS to r*, record,
// stop tests, progress), whose order fixes the seeded streams of every dataset.
CollectSummary CollectWithCameras(const CollectOptions& options, const CollectCameraFactory& camera,
                                  FlightDatasetWriter& out, const CollectProgressFn& progress,
                                  const nlohmann::json& render_config) {
  options.Validate();
  const auto wall0 = std::chrono::steady_clock::now();
  const Eigen::Vector3d r_star = TargetPosition(options.scenario);
  const std::vector<Eigen::Vector3d> starts = GridStarts(options.scenario);
  const json config = {{"format", "cwp-flightdata"},
                       {"collect", CollectOptionsToJson(options)},
                       {"render", render_config}};
  out.SetMetadata(config.dump(), options.seed, r_star);

  const double dt = 1.0 / options.camera_rate_hz;
  // Frame counts from integer arithmetic so t_i = i * dt exactly, with no drift.
  const long max_frames =
      static_cast<long>(std::floor(options.max_duration_s * options.camera_rate_hz + 1e-9)) + 1;
  const long hold_frames =
      static_cast<long>(std::ceil(options.converge_hold_s * options.camera_rate_hz - 1e-9));
  const double sigma = options.exploration_noise * options.pbvs.v_max;

  CollectSummary summary;
  const int total = static_cast<int>(starts.size());
  for (int k = 0; k < total; ++k) {
    auto vehicle = MakeCollectVehicle(options, k);
    vehicle->Reset(starts[k]);
    std::mt19937_64 rng(TrajectorySeed(options.seed, k, 1));
    std::normal_distribution<double> normal(0.0, 1.0);
    char label[32];
    std::snprintf(label, sizeof(label), "grid_%03d", k);
    const CollectCameraFn frames = camera ? camera(k) : CollectCameraFn();
    out.BeginTrajectory(label, starts[k]);
    long inside = 0;  // consecutive frames within the radius
    Eigen::Vector3d xi = Eigen::Vector3d::Zero();
    const long hold_noise_frames =
        options.exploration == "held"
            ? std::max(1L, static_cast<long>(
                               std::llround(options.exploration_hold_s * options.camera_rate_hz)))
            : 1L;
    bool converged = false;
    double err = 0.0, t_last = 0.0;
    for (long i = 0; i < max_frames; ++i) {
      const VehicleState& s = vehicle->state();
      const double t = static_cast<double>(i) * dt;
      err = (s.p_WB - r_star).norm();
      Eigen::Vector3d cmd = PbvsCommand(s.p_WB, r_star, options.pbvs);
      if (sigma > 0) {
        if (i % hold_noise_frames == 0)
          for (int a = 0; a < 3; ++a) xi(a) = normal(rng);
        const double scale = options.exploration_relative ? cmd.norm() / options.pbvs.v_max : 1.0;
        cmd += sigma * scale * xi;
        cmd = cmd.cwiseMax(-options.pbvs.v_max).cwiseMin(options.pbvs.v_max);
      }
      const Eigen::Vector4d q(s.q_WB.w(), s.q_WB.x(), s.q_WB.y(), s.q_WB.z());
      if (frames) {
        VehicleState at = s;
        at.t = t;
        CollectFrames f = frames(at);
        out.AddFrame(t, s.p_WB, s.v_WB, q, cmd, std::move(f.image), std::move(f.image_full));
      } else {
        out.AddFrame(t, s.p_WB, s.v_WB, q, cmd);
      }
      t_last = t;
      inside = err < options.converge_radius_m ? inside + 1 : 0;
      // `inside` frames span (inside - 1) * dt seconds of staying within the radius.
      if (inside >= 1 && inside - 1 >= hold_frames) {
        converged = true;
        break;
      }
      if (i + 1 < max_frames) vehicle->Advance(cmd, dt);
    }
    out.EndTrajectory();
    ++summary.trajectories;
    summary.converged += converged;
    summary.final_error_m.push_back(err);
    summary.converged_each.push_back(converged);
    summary.duration_s.push_back(t_last);
    summary.max_final_error_m = std::max(summary.max_final_error_m, err);
    summary.frames = out.num_frames();
    if (progress && !progress(CollectProgress{k, total, summary.frames, err, converged})) {
      summary.interrupted = k + 1 < total;
      break;
    }
  }
  summary.wall_time_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  return summary;
}

}  // namespace cwp
