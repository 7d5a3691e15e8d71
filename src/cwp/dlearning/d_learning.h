#pragma once
// D-learning (paper section 3.2, Algorithm 1): from trajectories, learn a
// quadratic Lyapunov function V(x) = x'Px (lyapunov_program.h), a D-function
// D(x, u) ~ dV/dt along f(x, u), and a policy c(x) that makes
// D(x_i, c(x_i)) <= -eta |x_i|^2 hold on the data with the largest eta.
//
// Torch-free interface: networks live behind the Policy / DFunction handles.
//
// Parametrization (docs/d-learning.md explains the choices):
//  - D(x, u) = |x|^2 N_D(xs/|xs|, (u/s_u)/|xs|, |xs|), xs = x/s_x, N_D a 4-layer
//    ReLU perceptron on these homogeneous features. V has its minimum at 0, so
//    dV/dt(0, u) = 2*0'P f = 0 for every u; the factor |x|^2 makes D vanish there
//    and turns the paper's constraint into N_D <= -eta. Near 0, dV/dt / |x|^2
//    depends on the direction of x and on u/|x| only, hence the features.
//  - c(x) = u_max .* tanh(N_c(x / s_x) - N_c(0)), N_c a 4-layer ReLU perceptron:
//    c(0) = 0 (the equilibrium) and |c_j| <= u_max_j, the action bound taken from
//    the data's own support (offline) or the actuator limit (online).
//
// Policy evaluation (paper eq. optimizationmm, with theta_g from the SDP):
//    minimize_D  mean r_i^2 + w_b * softmax_tau(|r_i|) + w_c * mean relu(N_D(x_i, c_k(x_i)) + eta_k)^2
//    r_i = (D(x_i, u_i) - Vdot_i) / |x_i|^2,  Vdot_i = (V(x_{i+1}) - V(x_i)) / dt_i
// a smooth surrogate of "minimize the worst residual b subject to
// D(x_i, c_k(x_i)) <= -eta_k |x_i|^2"; b = max_i |D(x_i,u_i) - Vdot_i| is reported.
//
// Policy improvement (paper eq. PolicyImprovement):
//    minimize_c  mean relu(q_target - q_i)^2 - softmin_tau(q_i) - nu mean(q_i)
//                + mu mean relu(|c(x_i) - c_ref(x_i)|/u_max - delta r_i)^2
//    q_target = upper quartile of q_i under c_ref (a moving version of "q_i >= eta")
//    r_i = min(1, |xs_i| / median |xs|)  (homogeneous trust region: a gain change near 0)
//    q_i = -N_D(x_i, c(x_i)) = -D(x_i, c(x_i)) / |x_i|^2
// eta_policy = min_i q_i is reported. The trust region (radius delta, as a
// fraction of u_max, around c_ref) keeps c where D has seen actions: c_ref is
// c_0 (behaviour clone of the data) offline, and c_k (whose data was just
// collected) online.
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "cwp/core/dataset.h"
#include "cwp/lyapunov/lyapunov_program.h"
#include "cwp/systems/system.h"

namespace cwp {

struct DLearningOptions {
  int hidden = 64;                 ///< width of the hidden layers of N_D and N_c
  int layers = 4;                  ///< perceptron layers (the paper: 4)
  LyapunovOptions lyapunov;        ///< the SDP of each policy-evaluation step
  // Policy evaluation (D fit).
  int d_steps = 500;               ///< Adam steps per iteration (warm started)
  double d_learning_rate = 2e-3;   ///< Adam
  double w_b = 0.1;                ///< weight of the soft worst residual
  double w_c = 1.0;                ///< weight of the constraint D(x, c_k(x)) <= -eta |x|^2
  // Policy improvement.
  int policy_steps = 500;          ///< Adam steps per iteration (warm started)
  double policy_learning_rate = 1e-3;
  double trust_region = 0.05;      ///< delta: allowed |c - c_ref| / u_max per iteration at |x| >= median |x| (linear below)
  double trust_weight = 1e4;       ///< mu (large: the trust region is meant to hold)
  double mean_weight = 0.05;       ///< nu: weight of the mean decrease next to the softmin
  double target_quantile = 0.75;   ///< q_target: this quantile of q under c_ref
  double softmin_temperature = 0.05;  ///< tau, in units of q (1/s)
  // Behaviour cloning of c_0 (offline initialization).
  int bc_steps = 800;              ///< Adam steps of the initial behaviour clone
  double bc_learning_rate = 2e-3;
  int batch_size = 512;
  // Algorithm 1.
  int max_iterations = 5;          ///< iteration cap
  double stop_tolerance = 0.02;    ///< stop when eta_policy > 0 and it changed less than this (relative)
  std::uint64_t seed = 1;          ///< every generator derives from it
  int num_threads = 0;             ///< libtorch threads; 0: all cores
  void Validate() const;
};

/// Online mode: the built-in system flies the current policy every iteration.
/// Policy evaluation of c_k solves the SDP on c_k's own clean trajectories (V
/// certifies the policy being evaluated) and fits D on the data of all policies
/// c_0..c_k (the paper's j = 0..k). A candidate c_{k+1} is accepted only if it
/// converges from every grid start c_k converged from, settles no slower (median
/// 2% settling time over the grid) and, when c_k was certified, its own
/// trajectories are certified; otherwise c_k is kept and the trust region halved.
struct OnlineOptions {
  int grid_starts = 25;            ///< training start states (System::GridStarts)
  int eval_starts = 50;            ///< held-out starts for the closed-loop evaluation
  RolloutOptions rollout;          ///< sample period, horizon; exploration_noise used for D data
  double exploration_noise = 0.3;  ///< for the exploratory rollouts (see RolloutOptions)
  int exploratory_per_start = 1;   ///< noisy rollouts per start and iteration
  void Validate() const;
};

/// A learned policy u = c(x). Cheap to copy (shared network).
class Policy {
 public:
  Policy();
  ~Policy();
  Policy(const Policy&);
  Policy& operator=(const Policy&);
  int state_dim() const;
  int action_dim() const;
  Eigen::VectorXd action_bound() const;
  /// u = c(x) for one state x (n).
  Eigen::VectorXd Act(const Eigen::VectorXd& x) const;
  /// Rows of `x` (N x n) -> rows of actions (N x m).
  Eigen::MatrixXd ActBatch(const Eigen::MatrixXd& x) const;
  /// Writes DIR/policy.pt (weights) and DIR/policy.json (shapes, scales, bounds).
  void Save(const std::filesystem::path& dir) const;
  /// Throws cwp::Error naming the file when DIR holds no valid policy.
  static Policy Load(const std::filesystem::path& dir);
  /// Adapter for rollouts.
  Controller AsController() const;

  struct Impl;
  std::shared_ptr<Impl> impl_;
};

/// The learned D-function D(x, u) ~ dV/dt.
class DFunction {
 public:
  DFunction();
  ~DFunction();
  /// Rows of x (N x n), u (N x m) -> D (N).
  Eigen::VectorXd Evaluate(const Eigen::MatrixXd& x, const Eigen::MatrixXd& u) const;
  void Save(const std::filesystem::path& dir) const;  ///< DIR/dfunction.pt + .json
  struct Impl;
  std::shared_ptr<Impl> impl_;
};

/// One iteration k of Algorithm 1.
struct IterationRecord {
  int k = 0;
  int num_trajectories = 0;        ///< trajectories in the SDP data
  int num_d_samples = 0;           ///< samples in the D fit
  double eta = 0.0;                ///< certified eta of the SDP [1/s]
  double a = 0.0;                  ///< SDP's a = -sigma
  bool certified = false;          ///< SDP certificate of the data
  std::string solver_status;
  double b = 0.0;                  ///< max |D(x_i,u_i) - Vdot_i| after the fit
  double b_relative = 0.0;         ///< max |r_i| (residual / |x|^2) [1/s]
  double d_loss = 0.0;             ///< final policy-evaluation loss
  double eta_policy_before = 0.0;  ///< min_i -D(x_i, c_k(x_i))/|x_i|^2 [1/s]
  double eta_policy = 0.0;         ///< min_i -D(x_i, c_{k+1}(x_i))/|x_i|^2 after improvement [1/s]
  double policy_satisfied_fraction = 0.0;  ///< fraction with D(x_i,c(x_i)) <= -eta_k |x_i|^2 (eta_k>0) or < 0
  double policy_loss = 0.0;
  double seconds = 0.0;
  // Online mode only: closed loop of c_{k+1} from the training grid.
  double closed_loop_converged_fraction = -1.0;
  double closed_loop_median_settling_time = -1.0;
  bool policy_accepted = true;     ///< online: false when c_{k+1} was rejected (see RunOnline)
  double candidate_converged_fraction = -1.0;  ///< online: closed loop of the candidate c_{k+1}
  double candidate_median_settling_time = -1.0;
  bool candidate_certified = false;  ///< online: SDP on the candidate's own trajectories
  double candidate_eta = 0.0;        ///< online: its certified eta [1/s]
};

using ProgressCallback = std::function<void(const IterationRecord&)>;

struct DLearningResult {
  Policy initial_policy;          ///< c_0 (behaviour clone offline; a network clone of the nominal law online)
  Policy policy;                  ///< the final c_K
  DFunction d_function;
  LyapunovSummary lyapunov;       ///< last policy evaluation's SDP
  std::vector<IterationRecord> iterations;
  std::string stop_reason;
  Dataset data;                   ///< all data used (online: every rollout)
  double seconds = 0.0;
};

/// Offline D-learning on a fixed dataset (needs m >= 1).
DLearningResult RunOffline(const Dataset& data, const DLearningOptions& options,
                           const ProgressCallback& progress = {});

/// One batch of closed-loop flights of a policy from the training starts: its
/// trajectories in the learning state (x, e.g. the latent error e) with the
/// actions it took, and how the flights went.
struct FlightBatch {
  Dataset data;                        ///< clean closed-loop trajectories (SDP data of this policy)
  double converged_fraction = 0.0;     ///< fraction of flights that converged
  double median_settling_time_s = 0.0; ///< over the converged flights (NaN if none)
};
/// Flies policy c_k (k = 1, 2, ...) and returns its batch; called once per iteration.
using FlyFunction = std::function<FlightBatch(const Policy& policy, int k)>;

/// Online D-learning where the flights come from outside (the simulator flying
/// from images, or a real vehicle): `initial` is the admissible controller c_0's
/// batch (e.g. the PBVS dataset in the latent space), on which V is solved. The
/// network c_0 (a behaviour clone of the initial data) is flown first, fly(c_0, 0):
/// the bar. Each iteration evaluates c_k (D on the flights of every policy so far,
/// for the last certified V), improves it, flies the candidate, fly(c_{k+1}, k+1),
/// and accepts it when it converges from at least the fraction of starts the bar
/// did and, when the bar's flights were certified, its own flights are certified
/// (with `require_no_slower` also when its median settling time is no longer); an
/// accepted candidate becomes the bar, and its flights' V the V when certified.
/// Every flight joins the D data; a rejected candidate is dropped, c_k kept and the
/// trust region halved.
DLearningResult RunOnlineWithFlights(const FlightBatch& initial, const FlyFunction& fly,
                                     const DLearningOptions& options, bool require_no_slower = false,
                                     const ProgressCallback& progress = {});

/// Online D-learning on a built-in system: c_0 is the system's nominal law; each
/// iteration flies c_k from the grid (clean rollouts: SDP data; exploratory
/// rollouts: D data) and the data of all policies so far is kept.
DLearningResult RunOnline(const System& system, const OnlineOptions& online,
                          const DLearningOptions& options, const ProgressCallback& progress = {});

}  // namespace cwp
