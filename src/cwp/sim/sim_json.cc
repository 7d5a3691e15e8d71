#include "cwp/sim/sim_json.h"

#include <limits>

namespace cwp {
using json = nlohmann::json;

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
const JsonRange kPositive = JsonRange::Open(0, kInf);
const JsonRange kNonNegative = JsonRange::ClosedOpen(0, kInf);
}  // namespace

const OptionsTable<ScenarioOptions>& ScenarioOptionsTable() {
  static const OptionsTable<ScenarioOptions> t = [] {
    OptionsTable<ScenarioOptions> t("scenario");
    t.Preset(
        "preset", &ScenarioOptions::preset,
        [](const std::string& name, ScenarioOptions* s) {
          *s = name == "sim" ? ScenarioOptions::Simulation() : ScenarioOptions::RealFlight();
          return true;
        },
        {"real", "sim"}, false,
        "the paper's setting to start from: real (1.6 m x 0.8 m box, 97 starts) or sim "
        "(22 m x 8 m, 301)");
    t.Field("target_distance_m", &ScenarioOptions::target_distance_m,
            "distance of r* from the painting [m]", kPositive);
    t.Field("painting_centre_height_m", &ScenarioOptions::painting_centre_height_m,
            "height of the painting's centre [m]");
    t.Vector3("box_size_m", &ScenarioOptions::box_size_m,
              "start box (depth x, width y, height z) centred on r* [m]", kNonNegative);
    t.Vector3i("grid_points", &ScenarioOptions::grid_points, "grid points per axis of the box", 1,
               std::numeric_limits<int>::max());
    t.Field("num_starts", &ScenarioOptions::num_starts,
            "grid points used as starts, the farthest from r* first",
            JsonRange::Closed(1, std::numeric_limits<int>::max()));
    return t;
  }();
  return t;
}

const OptionsTable<PbvsOptions>& PbvsOptionsTable() {
  static const OptionsTable<PbvsOptions> t = [] {
    OptionsTable<PbvsOptions> t("pbvs");
    t.Field("gain", &PbvsOptions::gain, "v = -gain (r - r*) [1/s]", kPositive);
    t.Field("v_max", &PbvsOptions::v_max, "saturation of each velocity component [m/s]", kPositive);
    return t;
  }();
  return t;
}

const OptionsTable<QuadrotorParams>& QuadrotorParamsTable() {
  static const OptionsTable<QuadrotorParams> t = [] {
    OptionsTable<QuadrotorParams> t("quadrotor");
    t.Preset(
        "name", &QuadrotorParams::name,
        [](const std::string& name, QuadrotorParams* p) {
          if (name == "tello")
            *p = QuadrotorParams::Tello();
          else if (name == "quad450")
            *p = QuadrotorParams::Quad450();
          else
            return false;  // a custom airframe: the other fields on the defaults
          return true;
        },
        {"quad450", "tello"}, true, "airframe to start from");
    t.Field("mass_kg", &QuadrotorParams::mass_kg, "mass [kg]", kPositive);
    t.Field("arm_length_m", &QuadrotorParams::arm_length_m, "centre to motor [m]", kPositive);
    t.Vector3("inertia_kg_m2", &QuadrotorParams::inertia_kg_m2,
              "diagonal inertia in the body frame [kg m^2]", kPositive);
    t.Field("max_motor_thrust_N", &QuadrotorParams::max_motor_thrust_N, "per motor [N]", kPositive);
    t.Field("yaw_moment_per_thrust_m", &QuadrotorParams::yaw_moment_per_thrust_m,
            "reaction torque per thrust [m]", kNonNegative);
    t.Field("motor_time_constant_s", &QuadrotorParams::motor_time_constant_s,
            "first-order lag of each motor [s]", kNonNegative);
    t.Field("drag_coefficient_N_s_m", &QuadrotorParams::drag_coefficient_N_s_m,
            "linear drag against the air velocity [N s/m]", kNonNegative);
    return t;
  }();
  return t;
}

const OptionsTable<QuadrotorOptions>& QuadrotorOptionsTable() {
  static const OptionsTable<QuadrotorOptions> t = [] {
    OptionsTable<QuadrotorOptions> t("quadrotor_options");
    t.Field("vel_p_xy", &QuadrotorOptions::vel_p_xy, "horizontal velocity P gain [1/s]", kPositive);
    t.Field("vel_i_xy", &QuadrotorOptions::vel_i_xy, "horizontal velocity I gain [1/s^2]",
            kNonNegative);
    t.Field("vel_p_z", &QuadrotorOptions::vel_p_z, "vertical velocity P gain [1/s]", kPositive);
    t.Field("vel_i_z", &QuadrotorOptions::vel_i_z, "vertical velocity I gain [1/s^2]",
            kNonNegative);
    t.Field("max_tilt_rad", &QuadrotorOptions::max_tilt_rad, "tilt limit of the thrust [rad]",
            JsonRange::Open(0, 1.5));
    t.Field("att_p", &QuadrotorOptions::att_p, "attitude gain [1/s]", kPositive);
    t.Field("rate_p", &QuadrotorOptions::rate_p, "body-rate loop bandwidth [1/s]", kPositive);
    t.Field("max_rate_rad_s", &QuadrotorOptions::max_rate_rad_s, "body-rate limit [rad/s]",
            kPositive);
    t.Field("yaw_rad", &QuadrotorOptions::yaw_rad,
            "held heading [rad] (collection faces the painting: pi)");
    t.Field("physics_rate_hz", &QuadrotorOptions::physics_rate_hz, "integration rate [Hz]",
            JsonRange::ClosedOpen(50, kInf));
    t.Field("wind_gust_std_m_s", &QuadrotorOptions::wind_gust_std_m_s,
            "stationary std of each gust component [m/s]", kNonNegative);
    t.Field("wind_gust_time_s", &QuadrotorOptions::wind_gust_time_s,
            "correlation time of the gusts [s]", kPositive);
    t.Vector3("mean_wind_m_s", &QuadrotorOptions::mean_wind_m_s, "mean wind in W [m/s]");
    t.Field("velocity_noise_std_m_s", &QuadrotorOptions::velocity_noise_std_m_s,
            "noise on the velocity estimate the autopilot uses [m/s]", kNonNegative);
    t.Field("command_latency_s", &QuadrotorOptions::command_latency_s,
            "delay of v_cmd before the autopilot sees it [s]", kNonNegative);
    t.Field("seed", &QuadrotorOptions::seed, "seed of the gusts and the noise");
    return t;
  }();
  return t;
}

json ToJson(const ScenarioOptions& s) { return ScenarioOptionsTable().Write(s); }
json ToJson(const QuadrotorParams& p) { return QuadrotorParamsTable().Write(p); }
json ToJson(const QuadrotorOptions& o) { return QuadrotorOptionsTable().Write(o); }

}  // namespace cwp
