#pragma once
// Data collection: fly every grid start of the scenario to r*
// with the admissible controller c_0 = PBVS (true position), optionally with
// Gaussian exploration noise on its commands, and record one row per camera
// frame into a FlightDatasetWriter.
//
// Per trajectory k (label "grid_KKK"), at camera frame i (t_i = i / camera_rate_hz):
//   state s_i = vehicle state at t_i; image_i = render(s_i) (when render is set);
//   v_cmd_i = sat_{v_max}(PbvsCommand(p_i, r*) + noise_i), noise_i = sigma * scale_i * xi_i,
//   xi ~ N(0, I) per axis (a new xi every frame, "white", or every
//   exploration_hold_s, "held"), sigma = exploration_noise, scale_i = v_max, or
//   |PbvsCommand(p_i, r*)| when exploration_relative (the noise then vanishes at
//   r* and every flight still converges), drawn from a generator seeded by (seed, k);
//   the frame (t_i, p_i, v_i, q_i, v_cmd_i, image_i) is recorded, then the vehicle
//   holds v_cmd_i for 1 / camera_rate_hz.
// The trajectory stops after the first frame at which |p - r*| < converge_radius_m
// has held for converge_hold_s, or when t reaches max_duration_s (not converged).
// The quadrotor of trajectory k uses QuadrotorOptions::seed mixed with (seed, k), so
// its disturbances differ per trajectory but are reproducible.
#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "cwp/core/options_table.h"
#include "cwp/flightdata/flight_dataset.h"
#include "cwp/sim/scenario.h"
#include "cwp/sim/vehicle.h"

namespace cwp {

struct CollectOptions {
  ScenarioOptions scenario = ScenarioOptions::RealFlight();
  PbvsOptions pbvs;
  std::string vehicle = "quadrotor";  ///< "quadrotor" or "kinematic"
  QuadrotorParams quadrotor = QuadrotorParams::Quad450();
  QuadrotorOptions quadrotor_options;
  double camera_rate_hz = 30.0;  ///< frames per second recorded
  double max_duration_s = 20.0;  ///< per trajectory
  double converge_radius_m = 0.02;
  double converge_hold_s = 1.0;    ///< stay within the radius this long, then stop
  double exploration_noise = 0.0;  ///< command noise std relative to pbvs.v_max (or |PBVS command|)
  std::string exploration = "white";  ///< "white" (per frame) or "held" (per exploration_hold_s)
  double exploration_hold_s = 0.5;    ///< held noise: time a value is held [s]
  bool exploration_relative = false;  ///< noise relative to |PBVS command| instead of v_max
  std::uint64_t seed = 1;

  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
};

/// The full options as JSON (every field), and back. FromJson starts from the
/// defaults (a "preset": "real"|"sim" key in "scenario" picks the preset first),
/// overrides the keys present, rejects unknown keys with cwp::Error naming them,
/// and validates.
nlohmann::json CollectOptionsToJson(const CollectOptions& o);
/// The declaration of every field (core/options_table.h), with the simulator's
/// tables nested: what CollectOptionsToJson/FromJson and Validate use.
const OptionsTable<CollectOptions>& CollectOptionsTable();
CollectOptions CollectOptionsFromJson(const nlohmann::json& j);

struct CollectProgress {
  int trajectory = 0;        ///< index of the trajectory just finished
  int total = 0;             ///< number of trajectories
  long frames = 0;           ///< frames recorded so far
  double final_error_m = 0;  ///< |p - r*| at the last frame of that trajectory
  bool converged = false;
};
/// Called after each trajectory; return false to stop the collection early.
using CollectProgressFn = std::function<bool(const CollectProgress&)>;

struct CollectSummary {
  int trajectories = 0;  ///< trajectories flown and recorded
  long frames = 0;
  int converged = 0;
  bool interrupted = false;  ///< the progress callback asked to stop
  double max_final_error_m = 0;
  double wall_time_s = 0;
  std::vector<double> final_error_m;  ///< per trajectory
  std::vector<bool> converged_each;   ///< per trajectory
  std::vector<double> duration_s;     ///< per trajectory, time of the last frame
};

/// The frames recorded for one state: the learning-resolution image (empty: none)
/// and optionally the full-resolution one.
struct CollectFrames {
  GrayImage image;
  GrayImage image_full;
};
/// The camera of one trajectory: state -> frames. Called once per recorded frame,
/// at increasing state.t (a stateful camera stream is fine).
using CollectCameraFn = std::function<CollectFrames(const VehicleState&)>;
/// Makes the camera of trajectory `index` (fresh per trajectory, so streams with
/// latency or drops restart with the trajectory; seed it from the index).
using CollectCameraFactory = std::function<CollectCameraFn(int index)>;

/// Flies every GridStarts(options.scenario) start to r* and records it into `out`,
/// with the frames of `camera(k)` for trajectory k (no images when `camera` is
/// empty). Metadata, interruption and Finish() as in the RenderFn overload below.
CollectSummary CollectWithCameras(const CollectOptions& options, const CollectCameraFactory& camera,
                                  FlightDatasetWriter& out, const CollectProgressFn& progress = {},
                                  const nlohmann::json& render_config = nullptr);

/// Flies every GridStarts(options.scenario) start to r* and records it into `out`.
/// Sets the writer metadata: config = {"format": "cwp-flightdata", "collect":
/// CollectOptionsToJson(options), "render": render_config}, seed, r*. Does not call
/// out.Finish() (the caller does, so an interrupted run leaves no DATA.h5).
/// With an empty `render`, no images are stored.
CollectSummary Collect(const CollectOptions& options, const RenderFn& render,
                       FlightDatasetWriter& out, const CollectProgressFn& progress = {},
                       const nlohmann::json& render_config = nullptr);

/// The vehicle described by the options for trajectory `index` (seeded per trajectory).
std::unique_ptr<Vehicle> MakeCollectVehicle(const CollectOptions& options, int index);

}  // namespace cwp
