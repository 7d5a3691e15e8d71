#include "cwp/sim/sim_json.h"

namespace cwp {
using json = nlohmann::json;

namespace {
template <typename V>
json Vec(const V& v) {
  json a = json::array();
  for (int i = 0; i < v.size(); ++i) a.push_back(v(i));
  return a;
}
}  // namespace

json ToJson(const ScenarioOptions& s) {
  return {{"preset", s.preset},
          {"target_distance_m", s.target_distance_m},
          {"painting_centre_height_m", s.painting_centre_height_m},
          {"box_size_m", Vec(s.box_size_m)},
          {"grid_points", Vec(s.grid_points)},
          {"num_starts", s.num_starts}};
}

json ToJson(const QuadrotorParams& p) {
  return {{"name", p.name},
          {"mass_kg", p.mass_kg},
          {"arm_length_m", p.arm_length_m},
          {"inertia_kg_m2", Vec(p.inertia_kg_m2)},
          {"max_motor_thrust_N", p.max_motor_thrust_N},
          {"yaw_moment_per_thrust_m", p.yaw_moment_per_thrust_m},
          {"motor_time_constant_s", p.motor_time_constant_s},
          {"drag_coefficient_N_s_m", p.drag_coefficient_N_s_m}};
}

json ToJson(const QuadrotorOptions& o) {
  return {{"vel_p_xy", o.vel_p_xy},
          {"vel_i_xy", o.vel_i_xy},
          {"vel_p_z", o.vel_p_z},
          {"vel_i_z", o.vel_i_z},
          {"max_tilt_rad", o.max_tilt_rad},
          {"att_p", o.att_p},
          {"rate_p", o.rate_p},
          {"max_rate_rad_s", o.max_rate_rad_s},
          {"yaw_rad", o.yaw_rad},
          {"physics_rate_hz", o.physics_rate_hz},
          {"wind_gust_std_m_s", o.wind_gust_std_m_s},
          {"wind_gust_time_s", o.wind_gust_time_s},
          {"mean_wind_m_s", Vec(o.mean_wind_m_s)},
          {"velocity_noise_std_m_s", o.velocity_noise_std_m_s},
          {"command_latency_s", o.command_latency_s},
          {"seed", o.seed}};
}

}  // namespace cwp
