#include "cwp/sim/vehicle.h"

#include <algorithm>
#include <cmath>

#include "cwp/core/error.h"

namespace cwp {
namespace {

constexpr double kGravity = 9.81;  // [m/s^2]

Eigen::Vector3d Vee(const Eigen::Matrix3d& S) { return {S(2, 1), S(0, 2), S(1, 0)}; }

// Number of physics steps covering `duration` at `rate_hz` (at least one).
int StepsFor(double duration, double rate_hz) {
  return std::max(1, static_cast<int>(std::ceil(duration * rate_hz - 1e-9)));
}

}  // namespace

// ---- KinematicVehicle ----
void KinematicVehicle::Reset(const Eigen::Vector3d& p_WB) {
  state_ = VehicleState();
  state_.p_WB = p_WB;
  state_.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(yaw_rad_, Eigen::Vector3d::UnitZ()));
}

void KinematicVehicle::Advance(const Eigen::Vector3d& v_cmd_W, double duration) {
  CWP_THROW_IF(!(duration > 0), "vehicle: duration must be > 0, got ", duration);
  CWP_THROW_IF(!v_cmd_W.allFinite(), "vehicle: non-finite velocity command");
  state_.p_WB += v_cmd_W * duration;  // exact for a held command
  state_.v_WB = v_cmd_W;
  state_.t += duration;
}

// ---- Parameters ----
QuadrotorParams QuadrotorParams::Quad450() {
  QuadrotorParams p;
  p.name = "quad450";
  return p;  // the in-class defaults are this airframe
}

QuadrotorParams QuadrotorParams::Tello() {
  QuadrotorParams p;
  p.name = "tello";
  p.mass_kg = 0.080;
  p.arm_length_m = 0.06;
  p.inertia_kg_m2 = {6.5e-5, 6.5e-5, 1.2e-4};  // ~ box of 98 x 92.5 x 41 mm, 80 g
  p.max_motor_thrust_N = 0.4;                  // thrust-to-weight ~2
  p.yaw_moment_per_thrust_m = 0.006;
  p.motor_time_constant_s = 0.015;
  p.drag_coefficient_N_s_m = 0.04;
  return p;
}

void QuadrotorParams::Validate() const {
  CWP_THROW_IF(!(mass_kg > 0), "quadrotor mass_kg must be > 0, got ", mass_kg);
  CWP_THROW_IF(!(arm_length_m > 0), "quadrotor arm_length_m must be > 0, got ", arm_length_m);
  CWP_THROW_IF(!(inertia_kg_m2.minCoeff() > 0), "quadrotor inertia_kg_m2 must be > 0");
  CWP_THROW_IF(!(4 * max_motor_thrust_N > 1.2 * mass_kg * kGravity),
               "quadrotor max_motor_thrust_N=", max_motor_thrust_N,
               " cannot lift the airframe with margin (need 4 f_max > 1.2 m g = ",
               1.2 * mass_kg * kGravity, " N)");
  CWP_THROW_IF(!(motor_time_constant_s >= 0), "quadrotor motor_time_constant_s must be >= 0");
  CWP_THROW_IF(!(drag_coefficient_N_s_m >= 0), "quadrotor drag_coefficient_N_s_m must be >= 0");
}

void QuadrotorOptions::Validate() const {
  for (double g : {vel_p_xy, vel_p_z, att_p, rate_p, max_rate_rad_s})
    CWP_THROW_IF(!(g > 0), "quadrotor gains must be > 0, got ", g);
  CWP_THROW_IF(!(vel_i_xy >= 0 && vel_i_z >= 0), "quadrotor integral gains must be >= 0");
  CWP_THROW_IF(!(max_tilt_rad > 0 && max_tilt_rad < 1.5), "max_tilt_rad must be in (0, 1.5), got ",
               max_tilt_rad);
  CWP_THROW_IF(!(physics_rate_hz >= 50), "physics_rate_hz must be >= 50, got ", physics_rate_hz);
  CWP_THROW_IF(!(wind_gust_std_m_s >= 0 && wind_gust_time_s > 0), "wind gust settings invalid");
  CWP_THROW_IF(!(velocity_noise_std_m_s >= 0), "velocity_noise_std_m_s must be >= 0");
  CWP_THROW_IF(!(command_latency_s >= 0), "command_latency_s must be >= 0, got ",
               command_latency_s);
}

std::unique_ptr<Vehicle> MakeVehicle(const std::string& kind, const QuadrotorParams& params,
                                     QuadrotorOptions options, double yaw_rad, std::uint64_t seed) {
  if (kind == "kinematic") return std::make_unique<KinematicVehicle>(yaw_rad);
  CWP_THROW_IF(kind != "quadrotor", "vehicle must be 'quadrotor' or 'kinematic', got '", kind, "'");
  options.yaw_rad = yaw_rad;
  options.seed = seed;
  return std::make_unique<Quadrotor>(params, options);
}

// ---- Quadrotor ----
Quadrotor::Quadrotor(QuadrotorParams params, QuadrotorOptions options)
    : params_(std::move(params)), options_(options), rng_(options.seed) {
  params_.Validate();
  options_.Validate();
  // X4 mixer. Motor positions (FLU): 1 (+a,+a) CCW, 2 (-a,+a) CW, 3 (-a,-a) CCW,
  // 4 (+a,-a) CW, a = L / sqrt(2). A thrust f at (x, y) gives the torque
  // r x f z = (y f, -x f, 0); a rotor spinning CCW (+z) feels drag torque -k f
  // about z, and a CW one +k f.
  const double a = params_.arm_length_m / std::sqrt(2.0), k = params_.yaw_moment_per_thrust_m;
  const double x[4] = {a, -a, -a, a}, y[4] = {a, a, -a, -a}, s[4] = {-1, 1, -1, 1};
  for (int i = 0; i < 4; ++i) {
    mixer_(0, i) = 1.0;
    mixer_(1, i) = y[i];
    mixer_(2, i) = -x[i];
    mixer_(3, i) = s[i] * k;
  }
  mixer_inv_ = mixer_.inverse();
  Reset(Eigen::Vector3d::Zero());
}

double Quadrotor::hover_motor_thrust_N() const { return params_.mass_kg * kGravity / 4.0; }

void Quadrotor::Reset(const Eigen::Vector3d& p_WB) {
  state_ = VehicleState();
  state_.p_WB = p_WB;
  state_.q_WB = Eigen::Quaterniond(Eigen::AngleAxisd(options_.yaw_rad, Eigen::Vector3d::UnitZ()));
  state_.motor_thrust_N.setConstant(hover_motor_thrust_N());
  vel_integral_.setZero();
  command_queue_.clear();
  active_command_.setZero();
  rng_.seed(options_.seed);
  wind_ = options_.mean_wind_m_s;
  saturated_steps_ = 0;
}

void Quadrotor::Advance(const Eigen::Vector3d& v_cmd_W, double duration) {
  CWP_THROW_IF(!(duration > 0), "vehicle: duration must be > 0, got ", duration);
  CWP_THROW_IF(!v_cmd_W.allFinite(), "vehicle: non-finite velocity command");
  const int steps = StepsFor(duration, options_.physics_rate_hz);
  const double dt = duration / steps;
  // The command becomes visible to the autopilot after the latency.
  command_queue_.emplace_back(state_.t + options_.command_latency_s, v_cmd_W);
  for (int s = 0; s < steps; ++s) {
    while (!command_queue_.empty() && command_queue_.front().first <= state_.t + 1e-12) {
      active_command_ = command_queue_.front().second;
      command_queue_.pop_front();
    }
    Step(active_command_, dt);
  }
}

Eigen::Vector4d Quadrotor::MotorCommands(const Eigen::Vector3d& v_sp_W, double dt) {
  const double m = params_.mass_kg;
  const Eigen::Matrix3d R = state_.q_WB.toRotationMatrix();
  // Velocity loop (PI) on the estimate, which may be noisy.
  Eigen::Vector3d v_est = state_.v_WB;
  if (options_.velocity_noise_std_m_s > 0)
    for (int i = 0; i < 3; ++i) v_est(i) += options_.velocity_noise_std_m_s * normal_(rng_);
  const Eigen::Vector3d err = v_sp_W - v_est;
  const Eigen::Vector3d kp(options_.vel_p_xy, options_.vel_p_xy, options_.vel_p_z);
  const Eigen::Vector3d ki(options_.vel_i_xy, options_.vel_i_xy, options_.vel_i_z);
  Eigen::Vector3d a_sp = kp.cwiseProduct(err) + ki.cwiseProduct(vel_integral_);
  // Thrust vector with gravity compensation, tilt-limited (horizontal part scaled).
  Eigen::Vector3d F = m * (a_sp + Eigen::Vector3d(0, 0, kGravity));
  F.z() = std::max(F.z(), 0.1 * m * kGravity);
  const double max_horizontal = F.z() * std::tan(options_.max_tilt_rad);
  const double horizontal = F.head<2>().norm();
  const bool tilt_limited = horizontal > max_horizontal;
  if (tilt_limited) F.head<2>() *= max_horizontal / horizontal;
  // Anti-windup: integrate only when not saturated by the tilt limit.
  if (!tilt_limited) vel_integral_ += err * dt;
  // Attitude setpoint: thrust direction, heading held at yaw_rad.
  const Eigen::Vector3d z_des = F.normalized();
  const Eigen::Vector3d heading(std::cos(options_.yaw_rad), std::sin(options_.yaw_rad), 0.0);
  const Eigen::Vector3d y_des = z_des.cross(heading).normalized();
  const Eigen::Vector3d x_des = y_des.cross(z_des);
  Eigen::Matrix3d R_des;
  R_des << x_des, y_des, z_des;
  const double thrust = F.dot(R.col(2));  // PX4: project onto the current body z
  // Attitude loop: geometric error on SO(3) -> body-rate setpoint.
  const Eigen::Vector3d e_R = 0.5 * Vee(R_des.transpose() * R - R.transpose() * R_des);
  Eigen::Vector3d w_sp = -options_.att_p * e_R;
  w_sp = w_sp.cwiseMax(-options_.max_rate_rad_s).cwiseMin(options_.max_rate_rad_s);
  // Rate loop: P with gyroscopic feed-forward.
  const Eigen::Vector3d J = params_.inertia_kg_m2;
  const Eigen::Vector3d& w = state_.w_B;
  const Eigen::Vector3d tau =
      J.cwiseProduct(options_.rate_p * (w_sp - w)) + w.cross(J.cwiseProduct(w));
  Eigen::Vector4d wrench(std::max(thrust, 0.0), tau.x(), tau.y(), tau.z());
  Eigen::Vector4d f = mixer_inv_ * wrench;
  const double f_max = params_.max_motor_thrust_N;
  if ((f.array() < 0).any() || (f.array() > f_max).any()) ++saturated_steps_;
  return f.cwiseMax(0.0).cwiseMin(f_max);
}

void Quadrotor::Step(const Eigen::Vector3d& v_cmd_W, double dt) {
  const Eigen::Vector4d f_cmd = MotorCommands(v_cmd_W, dt);
  // Wind gusts: Ornstein-Uhlenbeck around the mean wind (exact discretization).
  if (options_.wind_gust_std_m_s > 0) {
    const double phi = std::exp(-dt / options_.wind_gust_time_s);
    const double sd = options_.wind_gust_std_m_s * std::sqrt(1 - phi * phi);
    for (int i = 0; i < 3; ++i)
      wind_(i) = options_.mean_wind_m_s(i) + phi * (wind_(i) - options_.mean_wind_m_s(i)) +
                 sd * normal_(rng_);
  }
  // Rigid body + motor lag, RK4 with the motor command held over the step.
  struct X {
    Eigen::Vector3d p, v, w;
    Eigen::Quaterniond q;
    Eigen::Vector4d f;
  };
  const double m = params_.mass_kg;
  const Eigen::Vector3d J = params_.inertia_kg_m2;
  const double tau_m = params_.motor_time_constant_s;
  auto deriv = [&](const X& x) {
    X d;
    const Eigen::Vector4d wrench = mixer_ * x.f;
    const Eigen::Matrix3d R = x.q.normalized().toRotationMatrix();
    const Eigen::Vector3d thrust_W = R.col(2) * wrench(0);
    const Eigen::Vector3d drag = -params_.drag_coefficient_N_s_m * (x.v - wind_);
    d.p = x.v;
    d.v = (thrust_W + drag) / m + Eigen::Vector3d(0, 0, -kGravity);
    const Eigen::Vector3d tau = wrench.tail<3>();
    d.w = (tau - x.w.cross(J.cwiseProduct(x.w))).cwiseQuotient(J);
    const Eigen::Quaterniond wq(0, x.w.x(), x.w.y(), x.w.z());
    d.q.coeffs() = 0.5 * (x.q * wq).coeffs();
    d.f = tau_m > 0 ? Eigen::Vector4d((f_cmd - x.f) / tau_m) : Eigen::Vector4d::Zero();
    return d;
  };
  auto add = [](const X& x, const X& d, double h) {
    X y;
    y.p = x.p + h * d.p;
    y.v = x.v + h * d.v;
    y.w = x.w + h * d.w;
    y.q.coeffs() = x.q.coeffs() + h * d.q.coeffs();
    y.f = x.f + h * d.f;
    return y;
  };
  X x0{state_.p_WB, state_.v_WB, state_.w_B, state_.q_WB,
       tau_m > 0 ? state_.motor_thrust_N : f_cmd};
  const X k1 = deriv(x0), k2 = deriv(add(x0, k1, dt / 2)), k3 = deriv(add(x0, k2, dt / 2)),
          k4 = deriv(add(x0, k3, dt));
  X x1 = x0;
  x1.p += dt / 6 * (k1.p + 2 * k2.p + 2 * k3.p + k4.p);
  x1.v += dt / 6 * (k1.v + 2 * k2.v + 2 * k3.v + k4.v);
  x1.w += dt / 6 * (k1.w + 2 * k2.w + 2 * k3.w + k4.w);
  x1.q.coeffs() += dt / 6 * (k1.q.coeffs() + 2 * k2.q.coeffs() + 2 * k3.q.coeffs() + k4.q.coeffs());
  x1.f += dt / 6 * (k1.f + 2 * k2.f + 2 * k3.f + k4.f);
  state_.p_WB = x1.p;
  state_.v_WB = x1.v;
  state_.w_B = x1.w;
  state_.q_WB = x1.q.normalized();
  state_.motor_thrust_N = tau_m > 0 ? x1.f : f_cmd;
  state_.t += dt;
}

}  // namespace cwp
