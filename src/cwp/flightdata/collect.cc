#include "cwp/flightdata/collect.h"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <set>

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

template <typename V>
json Vec(const V& v) {
  json a = json::array();
  for (int i = 0; i < v.size(); ++i) a.push_back(v(i));
  return a;
}

/// Reads keys of `j` into fields by the strict rules of json_strict.h (an int
/// field takes only an integer that fits), rejecting unknown keys.
class Reader {
 public:
  Reader(const json& j, std::string where) : j_(j), where_(std::move(where)) {
    CWP_THROW_IF(!j.is_object(), "collect config: ", where_, " must be a JSON object");
  }
  template <typename T>
  void Get(const char* key, T& out) {
    seen_.insert(key);
    if (j_.contains(key)) out = JsonAs<T>(j_.at(key), Name(key));
  }
  template <typename Vec>
  void GetVec(const char* key, Vec& out) {
    seen_.insert(key);
    if (!j_.contains(key)) return;
    const json& a = j_.at(key);
    CWP_THROW_IF(!a.is_array() || static_cast<long>(a.size()) != out.size(), Name(key),
                 " must be an array of ", out.size(), " numbers");
    for (int i = 0; i < out.size(); ++i)
      out(i) = JsonAs<typename Vec::Scalar>(a[i], Name(key) + "[" + std::to_string(i) + "]");
  }
  const json& Sub(const char* key) {
    seen_.insert(key);
    static const json kEmpty = json::object();
    return j_.contains(key) ? j_.at(key) : kEmpty;
  }
  std::string Name(const char* key) const { return "collect config: " + where_ + "." + key; }
  void Finish() const {
    for (const auto& [k, v] : j_.items())
      CWP_THROW_IF(!seen_.count(k), "collect config: unknown key '", where_, ".", k, "'");
  }

 private:
  const json& j_;
  std::string where_;
  std::set<std::string> seen_;
};

}  // namespace

void CollectOptions::Validate() const {
  scenario.Validate();
  CWP_THROW_IF(!(pbvs.gain > 0), "collect pbvs.gain must be > 0, got ", pbvs.gain);
  CWP_THROW_IF(!(pbvs.v_max > 0), "collect pbvs.v_max must be > 0, got ", pbvs.v_max);
  CWP_THROW_IF(vehicle != "quadrotor" && vehicle != "kinematic", "collect vehicle must be ",
               "'quadrotor' or 'kinematic', got '", vehicle, "'");
  if (vehicle == "quadrotor") {
    quadrotor.Validate();
    quadrotor_options.Validate();
  }
  CWP_THROW_IF(!(camera_rate_hz > 0 && camera_rate_hz <= 1000), "collect camera_rate_hz must be ",
               "in (0, 1000], got ", camera_rate_hz);
  CWP_THROW_IF(!(max_duration_s > 0 && max_duration_s <= 3600), "collect max_duration_s must be ",
               "in (0, 3600], got ", max_duration_s);
  CWP_THROW_IF(!(converge_radius_m > 0), "collect converge_radius_m must be > 0, got ",
               converge_radius_m);
  CWP_THROW_IF(!(converge_hold_s >= 0), "collect converge_hold_s must be >= 0, got ",
               converge_hold_s);
  CWP_THROW_IF(!(exploration_noise >= 0 && exploration_noise <= 10),
               "collect exploration_noise must be in [0, 10], got ", exploration_noise);
  CWP_THROW_IF(exploration != "white" && exploration != "held",
               "collect exploration must be 'white' or 'held', got '", exploration, "'");
  CWP_THROW_IF(!(exploration_hold_s > 0 && exploration_hold_s <= 60),
               "collect exploration_hold_s must be in (0, 60], got ", exploration_hold_s);
}

json CollectOptionsToJson(const CollectOptions& o) {
  return json{
      {"scenario", ToJson(o.scenario)},
      {"pbvs", {{"gain", o.pbvs.gain}, {"v_max", o.pbvs.v_max}}},
      {"vehicle", o.vehicle},
      {"quadrotor", ToJson(o.quadrotor)},
      {"quadrotor_options", ToJson(o.quadrotor_options)},
      {"camera_rate_hz", o.camera_rate_hz},
      {"max_duration_s", o.max_duration_s},
      {"converge_radius_m", o.converge_radius_m},
      {"converge_hold_s", o.converge_hold_s},
      {"exploration_noise", o.exploration_noise},
      {"exploration", o.exploration},
      {"exploration_hold_s", o.exploration_hold_s},
      {"exploration_relative", o.exploration_relative},
      {"seed", o.seed},
  };
}

CollectOptions CollectOptionsFromJson(const json& j) {
  CollectOptions o;
  Reader r(j, "collect");
  {
    const json& sj = r.Sub("scenario");
    Reader s(sj, "scenario");
    std::string preset = "real";
    s.Get("preset", preset);
    CWP_THROW_IF(preset != "real" && preset != "sim",
                 "collect config: scenario.preset must be 'real' or 'sim', got '", preset, "'");
    o.scenario = preset == "sim" ? ScenarioOptions::Simulation() : ScenarioOptions::RealFlight();
    s.Get("target_distance_m", o.scenario.target_distance_m);
    s.Get("painting_centre_height_m", o.scenario.painting_centre_height_m);
    s.GetVec("box_size_m", o.scenario.box_size_m);
    s.GetVec("grid_points", o.scenario.grid_points);
    s.Get("num_starts", o.scenario.num_starts);
    s.Finish();
  }
  {
    Reader p(r.Sub("pbvs"), "pbvs");
    p.Get("gain", o.pbvs.gain);
    p.Get("v_max", o.pbvs.v_max);
    p.Finish();
  }
  r.Get("vehicle", o.vehicle);
  {
    const json& qj = r.Sub("quadrotor");
    Reader q(qj, "quadrotor");
    std::string name = "quad450";
    q.Get("name", name);
    if (name == "tello")
      o.quadrotor = QuadrotorParams::Tello();
    else if (name == "quad450")
      o.quadrotor = QuadrotorParams::Quad450();
    else
      o.quadrotor.name = name;  // custom airframe: every field from the defaults/overrides
    q.Get("mass_kg", o.quadrotor.mass_kg);
    q.Get("arm_length_m", o.quadrotor.arm_length_m);
    q.GetVec("inertia_kg_m2", o.quadrotor.inertia_kg_m2);
    q.Get("max_motor_thrust_N", o.quadrotor.max_motor_thrust_N);
    q.Get("yaw_moment_per_thrust_m", o.quadrotor.yaw_moment_per_thrust_m);
    q.Get("motor_time_constant_s", o.quadrotor.motor_time_constant_s);
    q.Get("drag_coefficient_N_s_m", o.quadrotor.drag_coefficient_N_s_m);
    q.Finish();
  }
  {
    Reader q(r.Sub("quadrotor_options"), "quadrotor_options");
    auto& qo = o.quadrotor_options;
    q.Get("vel_p_xy", qo.vel_p_xy);
    q.Get("vel_i_xy", qo.vel_i_xy);
    q.Get("vel_p_z", qo.vel_p_z);
    q.Get("vel_i_z", qo.vel_i_z);
    q.Get("max_tilt_rad", qo.max_tilt_rad);
    q.Get("att_p", qo.att_p);
    q.Get("rate_p", qo.rate_p);
    q.Get("max_rate_rad_s", qo.max_rate_rad_s);
    q.Get("yaw_rad", qo.yaw_rad);  // recorded; collection holds the heading facing the painting
    q.Get("physics_rate_hz", qo.physics_rate_hz);
    q.Get("wind_gust_std_m_s", qo.wind_gust_std_m_s);
    q.Get("wind_gust_time_s", qo.wind_gust_time_s);
    q.GetVec("mean_wind_m_s", qo.mean_wind_m_s);
    q.Get("velocity_noise_std_m_s", qo.velocity_noise_std_m_s);
    q.Get("command_latency_s", qo.command_latency_s);
    q.Get("seed", qo.seed);
    q.Finish();
  }
  r.Get("camera_rate_hz", o.camera_rate_hz);
  r.Get("max_duration_s", o.max_duration_s);
  r.Get("converge_radius_m", o.converge_radius_m);
  r.Get("converge_hold_s", o.converge_hold_s);
  r.Get("exploration_noise", o.exploration_noise);
  r.Get("exploration", o.exploration);
  r.Get("exploration_hold_s", o.exploration_hold_s);
  r.Get("exploration_relative", o.exploration_relative);
  r.Get("seed", o.seed);
  r.Finish();
  o.Validate();
  return o;
}

std::unique_ptr<Vehicle> MakeCollectVehicle(const CollectOptions& options, int index) {
  // The vehicle faces the painting (the camera looks at it).
  if (options.vehicle == "kinematic") return std::make_unique<KinematicVehicle>(kFacingPaintingYaw);
  CWP_THROW_IF(options.vehicle != "quadrotor", "collect vehicle must be 'quadrotor' or ",
               "'kinematic', got '", options.vehicle, "'");
  QuadrotorOptions qo = options.quadrotor_options;
  qo.yaw_rad = kFacingPaintingYaw;
  qo.seed = TrajectorySeed(options.seed ^ qo.seed, index, 2);
  return std::make_unique<Quadrotor>(options.quadrotor, qo);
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
