#pragma once
// Built-in dynamical systems with known answers, used by tests, examples and the
// online mode of D-learning, and the closed-loop simulation around them.
//
// Every system is xdot = f(x, u) with equilibrium x = 0, u = 0; the plant
// saturates actions to |u_j| <= action_bound()_j. States and actions are in SI
// units stated per system.
#include <Eigen/Core>
#include <cstdint>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "cwp/core/dataset.h"

namespace cwp {

/// A state-feedback controller u = c(x): state (n) -> action (m).
using Controller = std::function<Eigen::VectorXd(const Eigen::VectorXd&)>;

class System {
 public:
  virtual ~System() = default;
  virtual std::string name() const = 0;
  virtual int state_dim() const = 0;   ///< n
  virtual int action_dim() const = 0;  ///< m
  /// xdot = f(x, u) for state x (n) and the already saturated action u (m).
  virtual Eigen::VectorXd Dynamics(const Eigen::VectorXd& x, const Eigen::VectorXd& u) const = 0;
  /// The admissible (stabilizing) controller c_0 of the paper's Algorithm 1.
  virtual Eigen::VectorXd NominalControl(const Eigen::VectorXd& x) const = 0;
  /// Actuator limits (m), all > 0 (may be +inf).
  virtual Eigen::VectorXd action_bound() const = 0;
  /// Default training start states: an equally spaced grid of about `count`
  /// points in the system's start box (k = max(2, round(count^(1/n))) points per
  /// axis including the box faces, the origin removed when it is a grid point).
  virtual std::vector<Eigen::VectorXd> GridStarts(int count) const = 0;
  /// Held-out start states: `count` uniform random points in the same box, drawn
  /// with std::mt19937_64(seed), rejecting points with |x| < 0.05.
  virtual std::vector<Eigen::VectorXd> RandomStarts(int count, std::uint64_t seed) const = 0;
  /// Sampling period [s] and horizon [s] that suit this system.
  virtual double default_sample_period() const = 0;
  virtual double default_horizon() const = 0;
};

/// Names accepted by MakeSystem: "linear", "pendulum", "multicopter".
std::vector<std::string> SystemNames();
/// Throws cwp::Error listing the valid names when `name` is unknown.
std::unique_ptr<System> MakeSystem(const std::string& name);

/// How exploration noise xi(t) (m, unit variance per action) is drawn.
enum class ExplorationKind {
  /// u = c(x) + sigma |x| xi bound, a new xi every sample: proportional to |x|
  /// so the origin stays an equilibrium (online D-learning's rollouts).
  kProportional,
  /// u = c(x) + sigma xi bound, a new xi ~ N(0, I) every sample period.
  kWhite,
  /// u = c(x) + sigma xi bound, a new xi every exploration_hold_s seconds (held
  /// Gaussian noise, the usual way to log data for identification).
  kHeld,
  /// u = c(x) + sigma xi bound, xi an Ornstein-Uhlenbeck process of correlation
  /// time exploration_tau_s, stationary unit variance.
  kOrnsteinUhlenbeck,
};
/// "proportional", "white", "held", "ou"; throws cwp::Error listing them otherwise.
ExplorationKind ParseExplorationKind(const std::string& name);
const char* ExplorationKindName(ExplorationKind kind);

struct RolloutOptions {
  double sample_period = 0.02;  ///< time between recorded samples [s], > 0
  int substeps = 10;            ///< RK4 steps per sample period, >= 1
  double horizon = 10.0;        ///< trajectory duration [s], > sample_period
  /// Exploration noise level sigma (relative to the action bound; see
  /// ExplorationKind), held over each sample period. 0 disables it.
  double exploration_noise = 0.0;
  ExplorationKind exploration = ExplorationKind::kProportional;
  double exploration_hold_s = 0.5;  ///< kHeld: time a noise value is held [s], > 0
  double exploration_tau_s = 0.5;   ///< kOrnsteinUhlenbeck: correlation time [s], > 0
  double divergence_norm = 1e6;     ///< stop early when |x| exceeds this
  bool record_xdot = true;          ///< also store f(x_i, u_i) in Trajectory::xdot
  void Validate() const;
};

/// Simulates u = sat(c(x)) from x0 with RK4, recording (t, x, u[, xdot]) every
/// sample period (zero-order hold of u). `rng` is used only for exploration noise
/// and may be null when exploration_noise == 0 (then it is not touched).
/// Samples are t_i = i * sample_period for i = 0..floor(horizon / sample_period);
/// u_i is the saturated (noisy) action held over [t_i, t_i+1) and xdot_i =
/// f(x_i, u_i). Where a bound is infinite the noise scale is 1 instead of the
/// bound. The rollout stops after the first sample i >= 1 with |x_i| >
/// divergence_norm, or before a non-finite state; it throws cwp::Error if fewer
/// than two samples remain, or on bad options / shapes.
Trajectory Rollout(const System& system, const Controller& controller, const Eigen::VectorXd& x0,
                   const RolloutOptions& options, std::mt19937_64* rng);

/// Rollouts from each start, labelled "<prefix><index>". Trajectory `index` draws
/// its exploration noise from its own std::mt19937_64 seeded by a hash of (seed,
/// index), so each trajectory is independent of the others and of their order.
Dataset RolloutMany(const System& system, const Controller& controller,
                    const std::vector<Eigen::VectorXd>& starts, const RolloutOptions& options,
                    std::uint64_t seed, const std::string& prefix = "traj");

/// Closed-loop quality of one trajectory, from the sample norms r_i = |x(t_i)|
/// (Euclidean) and r_0 = |x0|:
///  - settling_time: with k the first index such that r_i <= settle_fraction r_0
///    for every i >= k, the time where log r crosses log(settle_fraction r_0),
///    interpolated linearly in log r between t_{k-1} and t_k (t_0 if k = 0); inf
///    when the last sample is above the threshold.
///  - converged: settling_time is finite, i.e. |x(T)| <= settle_fraction |x0|
///    and |x| stays there to the end of the trajectory.
///  - decay_rate: minus the least-squares slope of log r_i against t_i over the
///    samples i = 0..c, c the first index with r_c <= 1e-3 r_0 (the last sample
///    if none); samples with r_i = 0 are skipped; inf if fewer than two remain.
/// A trajectory starting at x0 = 0 is converged with settling_time 0 if it stays
/// at 0.
struct ClosedLoopMetrics {
  bool converged = false;       ///< settling_time < inf (see above)
  double settling_time = 0.0;   ///< [s]; inf if never settled
  double decay_rate = 0.0;      ///< exponential decay rate of |x| [1/s]
  double final_norm = 0.0;      ///< |x(T)|
  double max_norm_ratio = 0.0;  ///< max_t |x(t)| / |x0| (overshoot)
};

/// settle_fraction in (0, 1): e.g. 0.02 for the 2% settling time. Throws
/// cwp::Error for a trajectory with fewer than two samples.
ClosedLoopMetrics EvaluateTrajectory(const Trajectory& trajectory, double settle_fraction = 0.02);

/// Aggregate over many trajectories (medians average the two middle values of an
/// even count; all zero except median_settling_time = inf for no trajectories).
struct ClosedLoopSummary {
  int count = 0;
  double converged_fraction = 0.0;
  double median_settling_time = 0.0;  ///< over converged trajectories [s]; inf if none
  double median_decay_rate = 0.0;     ///< over all trajectories [1/s]
  double median_final_norm = 0.0;     ///< over all trajectories
  double max_overshoot = 0.0;         ///< max of max_norm_ratio
};
ClosedLoopSummary Summarize(const std::vector<ClosedLoopMetrics>& metrics);

// Concrete systems (also reachable through MakeSystem).

/// Non-normal linear system xdot = A x + B u, c_0(x) = K x. A + BK is Hurwitz
/// but A + BK + (A + BK)' is not negative definite, so V = |x|^2 is not a
/// Lyapunov function and the program must find a non-trivial P. n = 3, m = 1.
///   A = [1 2 0; 0 -0.5 2; 0 0 0.5] (eigenvalues 1, 0.5, -0.5: open-loop unstable),
///   B = [0; 0; 1], K = [-6 -7.375 -7] (eigenvalues of A + BK: -1, -2, -3).
/// max_t |exp((A+BK)t)| ~ 2.06 (at t ~ 0.73 s); |u| <= 100 is never active on the
/// start box, the cube [-1, 1]^3.
class LinearSystem : public System {
 public:
  LinearSystem();
  const Eigen::MatrixXd& A() const { return A_; }
  const Eigen::MatrixXd& B() const { return B_; }
  const Eigen::MatrixXd& K() const { return K_; }
  /// Closed-loop matrix A + B K.
  Eigen::MatrixXd ClosedLoopA() const { return A_ + B_ * K_; }
  std::string name() const override { return "linear"; }
  int state_dim() const override { return 3; }
  int action_dim() const override { return 1; }
  Eigen::VectorXd Dynamics(const Eigen::VectorXd& x, const Eigen::VectorXd& u) const override;
  Eigen::VectorXd NominalControl(const Eigen::VectorXd& x) const override;
  Eigen::VectorXd action_bound() const override;
  std::vector<Eigen::VectorXd> GridStarts(int count) const override;
  std::vector<Eigen::VectorXd> RandomStarts(int count, std::uint64_t seed) const override;
  double default_sample_period() const override { return 0.02; }
  double default_horizon() const override { return 12.0; }

 private:
  Eigen::MatrixXd A_, B_, K_;
};

/// Torque-limited pendulum balanced upright. State x = (theta [rad] from upright,
/// omega [rad/s]); action u = torque [N m], |u| <= u_max < m g l (it cannot hold
/// the pendulum horizontal). ml^2 thetaddot = m g l sin(theta) - b omega + u.
/// c_0 is a conservative PD law (stabilizing, slow): from every start in the box
/// |theta| <= 0.5 rad, |omega| <= 1 rad/s it settles to 2% of |x0| in 3-5 s
/// (median ~4.1 s over GridStarts(25)), saturating on the extreme starts, while
/// a saturated PD with kp = 30, kd = 6 settles in ~1.6 s.
class PendulumSystem : public System {
 public:
  double mass_kg = 1.0, length_m = 1.0, damping = 0.1, gravity = 9.81;
  double torque_limit = 8.0;   ///< [N m]; 6 is too weak to recover (0.5, 1) with c_0
  double kp = 14.0, kd = 2.0;  ///< c_0 gains: u = -kp theta - kd omega
  std::string name() const override { return "pendulum"; }
  int state_dim() const override { return 2; }
  int action_dim() const override { return 1; }
  Eigen::VectorXd Dynamics(const Eigen::VectorXd& x, const Eigen::VectorXd& u) const override;
  Eigen::VectorXd NominalControl(const Eigen::VectorXd& x) const override;
  Eigen::VectorXd action_bound() const override;
  std::vector<Eigen::VectorXd> GridStarts(int count) const override;
  std::vector<Eigen::VectorXd> RandomStarts(int count, std::uint64_t seed) const override;
  double default_sample_period() const override { return 0.05; }
  double default_horizon() const override { return 10.0; }
};

/// Multicopter position under a semi-autonomous autopilot (paper eq. (drone)):
/// x = r - r* [m] (3), u = commanded velocity v [m/s] (3), rdot = v, |v_j| <= v_max.
/// c_0 is PBVS: v = -gain * x saturated at v_max (as with the paper's data).
class MulticopterPositionSystem : public System {
 public:
  double gain = 0.6;   ///< [1/s]
  double v_max = 0.5;  ///< [m/s]
  /// Start box |x_j| <= box_half_extent_m_j (real-flight preset, 1.6 x 0.8 m).
  Eigen::Vector3d box_half_extent_m{0.8, 0.4, 0.4};
  std::string name() const override { return "multicopter"; }
  int state_dim() const override { return 3; }
  int action_dim() const override { return 3; }
  Eigen::VectorXd Dynamics(const Eigen::VectorXd& x, const Eigen::VectorXd& u) const override;
  Eigen::VectorXd NominalControl(const Eigen::VectorXd& x) const override;
  Eigen::VectorXd action_bound() const override;
  std::vector<Eigen::VectorXd> GridStarts(int count) const override;
  std::vector<Eigen::VectorXd> RandomStarts(int count, std::uint64_t seed) const override;
  double default_sample_period() const override { return 0.05; }
  double default_horizon() const override { return 12.0; }
};

}  // namespace cwp
