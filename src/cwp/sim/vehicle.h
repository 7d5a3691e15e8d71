#pragma once
// Multicopter vehicle models for the visual-servoing simulator.
//
// Frames: world W is z-up (gravity along -z_W), body B is FLU (x forward, y left,
// z up; thrust along +z_B). Positions p_WB [m], velocities v_WB [m/s] in W,
// attitude q_WB (rotation taking B coordinates to W), body rates w_B [rad/s].
//
// Both models take a commanded velocity v_cmd in W [m/s] (the semi-autonomous
// autopilot interface of the paper, eq. (drone)):
//  - KinematicVehicle: p_dot = v_cmd exactly (the paper's model).
//  - Quadrotor: a 6-DoF rigid body (X4 airframe) under a PX4-style cascade:
//    velocity PI -> acceleration -> thrust vector and attitude setpoint (yaw
//    held at QuadrotorOptions::yaw_rad) -> attitude P (geometric error on SO(3)) -> body-rate P
//    with gyroscopic feed-forward -> X4 mixer -> per-motor thrust saturation [0, max_motor_thrust]
//    and first-order motor lag. Velocity commands are tracked with realistic lag and the body tilts
//    while accelerating. Optional wind gusts (Ornstein-Uhlenbeck, acting through linear drag),
//    velocity-estimate noise, and command latency; every random source is seeded.
// All control loops run at the physics rate (default 400 Hz, RK4) — PX4 runs
// its rate loop at that order and the outer loops slower; one rate keeps the
// model small and is faster than any loop it replaces.
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <random>
#include <string>

#include "cwp/core/image.h"

namespace cwp {

struct VehicleState {
  double t = 0.0;                                            ///< [s]
  Eigen::Vector3d p_WB = Eigen::Vector3d::Zero();            ///< position [m]
  Eigen::Vector3d v_WB = Eigen::Vector3d::Zero();            ///< velocity [m/s]
  Eigen::Quaterniond q_WB = Eigen::Quaterniond::Identity();  ///< attitude
  Eigen::Vector3d w_B = Eigen::Vector3d::Zero();             ///< body rates [rad/s]
  Eigen::Vector4d motor_thrust_N = Eigen::Vector4d::Zero();  ///< per motor [N]
};

/// Produces the camera frame seen from a vehicle state (the renderer composes the
/// camera mount with the body pose). An empty function means "no camera".
using RenderFn = std::function<GrayImage(const VehicleState&)>;

/// A vehicle driven by velocity commands.
class Vehicle {
 public:
  virtual ~Vehicle() = default;
  /// Hover (at rest, level) at p_WB, t = 0.
  virtual void Reset(const Eigen::Vector3d& p_WB) = 0;
  /// Advances by `duration` [s] (> 0) holding the velocity command v_cmd_W [m/s].
  virtual void Advance(const Eigen::Vector3d& v_cmd_W, double duration) = 0;
  virtual const VehicleState& state() const = 0;
  virtual std::string name() const = 0;
};

/// The paper's model: p_dot = v_cmd, level attitude at a fixed heading, no lag.
class KinematicVehicle : public Vehicle {
 public:
  /// yaw_rad: the held heading (rotation of B about z_W) [rad].
  explicit KinematicVehicle(double yaw_rad = 0.0) : yaw_rad_(yaw_rad) {}
  void Reset(const Eigen::Vector3d& p_WB) override;
  void Advance(const Eigen::Vector3d& v_cmd_W, double duration) override;
  const VehicleState& state() const override { return state_; }
  std::string name() const override { return "kinematic"; }

 private:
  double yaw_rad_ = 0.0;
  VehicleState state_;
};

/// Airframe of an X4 quadrotor (motors at +-45 deg from x_B, spinning
/// alternately; motor 1 front-left CCW, 2 rear-left CW, 3 rear-right CCW,
/// 4 front-right CW, seen from above).
struct QuadrotorParams {
  std::string name;
  double mass_kg = 1.5;
  double arm_length_m = 0.225;                            ///< centre to motor (450 mm diagonal)
  Eigen::Vector3d inertia_kg_m2{0.0123, 0.0123, 0.0224};  ///< diagonal, body frame
  double max_motor_thrust_N = 8.0;                        ///< per motor
  double yaw_moment_per_thrust_m = 0.016;                 ///< reaction torque / thrust
  double motor_time_constant_s = 0.02;                    ///< first-order lag of each motor
  double drag_coefficient_N_s_m = 0.3;                    ///< linear drag against the air velocity

  /// The paper's simulated airframe: 1.5 kg, 450 mm diagonal.
  static QuadrotorParams Quad450();
  /// DJI Tello: 80 g, ~98 mm x 92.5 mm, thrust-to-weight ~2.
  static QuadrotorParams Tello();
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
};

struct QuadrotorOptions {
  // Cascade gains (PX4-style defaults: MPC_XY_VEL_P_ACC 1.8, MPC_XY_VEL_I_ACC 0.4,
  // MPC_Z_VEL_P_ACC 4, MPC_Z_VEL_I_ACC 2, MC_ROLL_P 6.5).
  double vel_p_xy = 1.8;      ///< [1/s]
  double vel_i_xy = 0.4;      ///< [1/s^2]
  double vel_p_z = 4.0;       ///< [1/s]
  double vel_i_z = 2.0;       ///< [1/s^2]
  double max_tilt_rad = 0.6;  ///< tilt limit of the thrust vector (~35 deg)
  double att_p = 6.5;         ///< attitude gain [1/s]
  double rate_p = 20.0;       ///< body-rate loop bandwidth [1/s]
  double max_rate_rad_s = 3.5;
  double yaw_rad = 0.0;  ///< held heading [rad] (the scenario faces the painting: pi)
  double physics_rate_hz = 400.0;
  // Disturbances.
  double wind_gust_std_m_s = 0.0;  ///< stationary std of each wind component
  double wind_gust_time_s = 2.0;   ///< correlation time of the gusts
  Eigen::Vector3d mean_wind_m_s = Eigen::Vector3d::Zero();
  double velocity_noise_std_m_s = 0.0;  ///< noise on the velocity estimate the loop uses
  double command_latency_s = 0.0;       ///< delay of v_cmd before the autopilot sees it
  std::uint64_t seed = 1;
  void Validate() const;
};

class Quadrotor : public Vehicle {
 public:
  Quadrotor(QuadrotorParams params, QuadrotorOptions options);
  void Reset(const Eigen::Vector3d& p_WB) override;
  void Advance(const Eigen::Vector3d& v_cmd_W, double duration) override;
  const VehicleState& state() const override { return state_; }
  std::string name() const override { return "quadrotor:" + params_.name; }
  const QuadrotorParams& params() const { return params_; }
  /// Thrust needed to hover per motor [N].
  double hover_motor_thrust_N() const;
  /// Number of physics steps in which at least one motor hit a thrust limit.
  long saturated_steps() const { return saturated_steps_; }
  /// Current wind velocity [m/s] (W).
  const Eigen::Vector3d& wind_m_s() const { return wind_; }

 private:
  void Step(const Eigen::Vector3d& v_cmd_W, double dt);
  Eigen::Vector4d MotorCommands(const Eigen::Vector3d& v_sp_W, double dt);

  QuadrotorParams params_;
  QuadrotorOptions options_;
  VehicleState state_;
  Eigen::Matrix4d mixer_;  // [T, tau_x, tau_y, tau_z] = mixer_ * f
  Eigen::Matrix4d mixer_inv_;
  Eigen::Vector3d vel_integral_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d wind_ = Eigen::Vector3d::Zero();
  std::deque<std::pair<double, Eigen::Vector3d>> command_queue_;  // (time seen, v_cmd)
  Eigen::Vector3d active_command_ = Eigen::Vector3d::Zero();
  std::mt19937_64 rng_;
  std::normal_distribution<double> normal_{0.0, 1.0};
  long saturated_steps_ = 0;
};

/// The one vehicle factory (collection, evaluation, the Python environment):
/// "kinematic" (a KinematicVehicle) or "quadrotor" (`params` under `options`),
/// holding the heading `yaw_rad`, with `seed` for the quadrotor's disturbances.
/// Throws cwp::Error naming `kind` otherwise.
std::unique_ptr<Vehicle> MakeVehicle(const std::string& kind, const QuadrotorParams& params,
                                     QuadrotorOptions options, double yaw_rad, std::uint64_t seed);

}  // namespace cwp
