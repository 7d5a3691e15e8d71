#pragma once
// D-learning (paper section 3.2, Algorithm 1): from trajectories of one or more
// policies, learn V(x) = x'Px, a D-function D(x, u) ~ dV/dt along f(x, u), and
// a policy c(x) that makes D(x_i, c(x_i)) <= -eta |x_i|^2 (or <= -eta V(x_i))
// hold on the data with the largest eta.
//
// Torch-free interface: the policy network lives behind the Policy handle.
//
// Policy evaluation (paper eq. optimizationmm) is the joint convex program of
// policy_evaluation.h: D = x'Qx + 2x'Ru fitted by least squares to the measured
// dV/dt of every pair of every policy so far (at the chord's midpoint), V chosen
// so that D decreases at the evaluated policy's own actions. V need not decrease
// along exploratory pairs. docs/d-learning.md and docs/policy-evaluation.md.
//
// Policy improvement (paper eq. PolicyImprovement) with D_k, P_k fixed:
//    maximize over c  softmin_tau(q_i) + nu mean(q_i) - mean relu(q_target - q_i)^2
//    subject to the trust region |c(x_i) - c_ref(x_i)|_j / u_max_j <= delta r_i
//    q_i = -D_k(x_i, c(x_i)) / |x_i|^2   (norm form)  or  / V_k(x_i)  (rate form)
//    r_i = min(1, |xs_i| / median |xs|)  (homogeneous: a gain change near 0)
// The trust region keeps c where D has seen actions: by default delta is the
// data's own spread of actions around c_0 (the exploration), measured, not set.
//  - c(x) = u_max .* tanh(N_c(x / s_x) - N_c(0)), N_c a 4-layer ReLU perceptron:
//    c(0) = 0 (the equilibrium) and |c_j| <= u_max_j, the data's action range.
// Offline, a candidate c_{k+1} is kept when its own evaluation (the joint
// program with its actions) certifies at least c_k's eta; otherwise c_k is kept
// and delta halved.
#include <Eigen/Core>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "cwp/core/dataset.h"
#include "cwp/lyapunov/lyapunov_program.h"
#include "cwp/lyapunov/policy_evaluation.h"
#include "cwp/systems/system.h"

namespace cwp {

struct DLearningOptions {
  int hidden = 64;  ///< width of the hidden layers of N_c
  int layers = 4;   ///< perceptron layers (the paper: 4)
  /// The joint policy evaluation (its `lyapunov` member: normalization w,
  /// solver, noise floor; `form`: norm or rate; ridge; held-out trajectories).
  /// D-learning uses the rate form by default: it stays informative for a policy
  /// D does not certify (the norm form then collapses to P ~ 0, eta ~ 0; see
  /// docs/policy-evaluation.md for the comparison).
  PolicyEvaluationOptions evaluation = [] {
    PolicyEvaluationOptions o;
    o.form = DecreaseForm::kRate;
    return o;
  }();
  // Policy improvement.
  int policy_steps = 500;  ///< Adam steps per iteration (warm started)
  double policy_learning_rate = 1e-3;
  /// delta: allowed |c - c_ref| / u_max per iteration at |x| >= median |x|
  /// (linear below). < 0: derived from the data, the median spread of the logged
  /// actions around c_0 at that radius (the exploration).
  double trust_region = -1.0;
  double trust_weight = 1e4;  ///< mu (large: the trust region is meant to hold); 0: no trust region
  double mean_weight = 0.05;  ///< nu: weight of the mean decrease next to the softmin
  double target_quantile = 0.75;      ///< q_target: this quantile of q under c_ref
  double softmin_temperature = 0.05;  ///< tau, relative to the median q of c_ref
  // Behaviour cloning of c_0 (offline initialization).
  int bc_steps = 800;  ///< Adam steps of the initial behaviour clone
  double bc_learning_rate = 2e-3;
  int batch_size = 512;
  // Algorithm 1.
  int max_iterations = 5;        ///< iteration cap
  double stop_tolerance = 0.02;  ///< stop when the certified eta changed less than this (relative)
  std::uint64_t seed = 1;        ///< every generator derives from it
  int num_threads = 0;           ///< libtorch threads; 0: all cores
  void Validate() const;
};

/// Online mode: the built-in system flies the current policy every iteration
/// (clean and exploratory rollouts). Policy evaluation of c_k is the joint
/// program on the data of all policies c_0..c_k (the paper's j = 0..k). A
/// candidate c_{k+1} is accepted only if it converges from every grid start c_k
/// converged from, settles no slower (median 2% settling time over the grid)
/// and, when c_k was certified, it is certified too; otherwise c_k is kept and
/// the trust region halved.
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

/// The learned D-function D(x, u) = x'Qx + 2x'Ru ~ dV/dt for V(x) = x'Px.
class DFunction {
 public:
  DFunction();
  ~DFunction();
  /// Rows of x (N x n), u (N x m) -> D (N).
  Eigen::VectorXd Evaluate(const Eigen::MatrixXd& x, const Eigen::MatrixXd& u) const;
  const QuadraticDFunction& basis() const;
  const Eigen::MatrixXd& P() const;                   ///< the V this D is the derivative of
  void Save(const std::filesystem::path& dir) const;  ///< DIR/dfunction.json
  /// Throws cwp::Error naming the file when DIR holds no valid D-function.
  static DFunction Load(const std::filesystem::path& dir);
  struct Impl;
  std::shared_ptr<Impl> impl_;
};

/// One iteration k of Algorithm 1.
struct IterationRecord {
  int k = 0;
  int num_trajectories = 0;  ///< trajectories in the evaluation data (all policies so far)
  int num_d_samples = 0;     ///< pairs in the D fit
  // Policy evaluation of c_k (the joint program).
  double eta = 0.0;  ///< certified eta of c_k under D_k [1/s] (in the evaluation's form)
  double eta_norm = 0.0, eta_rate = 0.0;  ///< both forms of c_k's decrease [1/s]
  double median_rate = 0.0;               ///< median rate of c_k on the states [1/s]
  double a = 0.0;                         ///< the program's a = -sigma
  bool certified = false;                 ///< c_k certified by D_k on the data
  double satisfied_fraction = 0.0;        ///< c_k: states with D_k(x, c_k(x)) decreasing
  double region_fraction = 0.0;           ///< c_k: states in the certified sublevel set (1: all)
  double settling_bound_s =
      0.0;  ///< c_k: the certificate's 2% time (of the region when not all) [s]
  std::string solver_status;
  double b = 0.0;               ///< max |D(m_i,u_i) - Vdot_i| / |m_i|^2 on the fitted pairs [1/s]
  double b_rms = 0.0;           ///< rms of the same [1/s]
  double b_rms_heldout = -1.0;  ///< on held-out trajectories (-1: none)
  double heldout_satisfied_fraction = -1.0;  ///< c_k's decrease at eta on held-out states
  // Policy improvement.
  double trust_region = 0.0;               ///< delta used
  double eta_policy_before = 0.0;          ///< min_i q_i of c_k under D_k [1/s] (= eta)
  double eta_policy = 0.0;                 ///< min_i q_i of c_{k+1} predicted by D_k [1/s]
  double policy_satisfied_fraction = 0.0;  ///< c_{k+1} predicted by D_k: q_i > max(eta_k, 0)
  double policy_loss = 0.0;
  double drift = 0.0;  ///< median |c_{k+1}(x) - c_0(x)|_inf / u_max on the states
  // The candidate's own evaluation (offline: the joint program with its actions).
  double candidate_eta = 0.0;  ///< [1/s]
  bool candidate_certified = false;
  bool policy_accepted = true;  ///< false when c_{k+1} was rejected and c_k kept
  double seconds = 0.0;
  /// The policy improvement's share of `seconds` (its Adam steps: the libtorch
  /// part of an iteration; the rest is the evaluations' programs) and the states
  /// it trained on.
  double improvement_seconds = 0.0;
  int improvement_states = 0;
  // Online mode only: closed loop of the candidate and of the kept policy.
  double closed_loop_converged_fraction = -1.0;
  double closed_loop_median_settling_time = -1.0;
  double candidate_converged_fraction = -1.0;
  double candidate_median_settling_time = -1.0;
};

using ProgressCallback = std::function<void(const IterationRecord&)>;

/// The behaviour clone c_0: its loss on held-out samples (MSE / u_max^2) and the
/// Adam steps of the kept network (early stopping on that loss).
struct BehaviourCloneSummary {
  double validation_loss = 0.0;
  int steps = 0;
  /// "least squares + perceptron", or "instrumental variables (linear)": when
  /// the exploration is colored, E[u | x] is not c_0 (the noise that drives x is
  /// still acting), and a linear feedback estimated with x lagged past the
  /// noise's correlation time as the instrument is the other candidate; the one
  /// the joint evaluation rates better is c_0.
  std::string method = "least squares + perceptron";
  double residual_autocorrelation =
      0.0;                 ///< lag-1 autocorrelation of u - c_0(x) along trajectories
  int instrument_lag = 0;  ///< samples (instrumental variables only)
  /// Under colored exploration both clones are candidates and D's evaluation
  /// picks c_0: the other one's method and eta (empty when there was no other).
  std::string alternative;
  double alternative_eta = 0.0;
};

struct DLearningResult {
  Policy
      initial_policy;  ///< c_0 (behaviour clone offline; a network clone of the nominal law online)
  Policy policy;       ///< the final c_K
  DFunction d_function;                 ///< D of the final policy's evaluation
  PolicyEvaluation initial_evaluation;  ///< the joint program for c_0 on the data
  PolicyEvaluation evaluation;          ///< the joint program for the final policy
  /// The strict program on the data (V decreasing on every logged pair): the
  /// certificate of the logged closed loop itself, evidence beside the learned D.
  LyapunovSummary data_certificate;
  bool has_data_certificate = false;
  double trust_region = 0.0;    ///< delta of the first iteration (derived or given)
  double support = 0.0;         ///< offline: the band around c_0 the policy stays in (0: none)
  BehaviourCloneSummary clone;  ///< how c_0 was cloned
  std::vector<IterationRecord> iterations;
  std::vector<Policy>
      iteration_policies;  ///< c_{k+1} as kept after iteration k (c_k when rejected)
  std::string stop_reason;
  Dataset data;  ///< all data used (online: every rollout)
  double seconds = 0.0;
};

/// Offline D-learning on a fixed dataset (needs m >= 1).
DLearningResult RunOffline(const Dataset& data, const DLearningOptions& options,
                           const ProgressCallback& progress = {});

/// One batch of closed-loop flights of a policy from the training starts: its
/// trajectories in the learning state (x, e.g. the latent error e) with the
/// actions it took, and how the flights went.
struct FlightBatch {
  Dataset data;                         ///< closed-loop trajectories of this policy
  double converged_fraction = 0.0;      ///< fraction of flights that converged
  double median_settling_time_s = 0.0;  ///< over the converged flights (NaN if none)
};
/// Flies policy c_k (k = 1, 2, ...) and returns its batch; called once per iteration.
using FlyFunction = std::function<FlightBatch(const Policy& policy, int k)>;

/// Online D-learning where the flights come from outside (the simulator flying
/// from images, or a real vehicle): `initial` is the logged data of the
/// admissible controller c_0 (e.g. the PBVS dataset in the latent space, with
/// exploration). The network c_0 (a behaviour clone of the initial data) is
/// flown first, fly(c_0, 0): the bar. Each iteration evaluates c_k with the joint
/// program on the data of every policy so far (so V and D change as flights are
/// added), improves it, flies the candidate, fly(c_{k+1}, k+1), and accepts it
/// when it converges from at least the fraction of starts the bar did (with
/// `require_no_slower` also when its median settling time is no longer) and,
/// when c_k was certified, the candidate is certified on the data including its
/// own flights. Every flight joins the data; a rejected candidate is dropped,
/// c_k kept and the trust region halved.
DLearningResult RunOnlineWithFlights(const FlightBatch& initial, const FlyFunction& fly,
                                     const DLearningOptions& options,
                                     bool require_no_slower = false,
                                     const ProgressCallback& progress = {});

/// Online D-learning on a built-in system: c_0 is the system's nominal law; each
/// iteration flies c_k from the grid (clean and exploratory rollouts) and the
/// data of all policies so far is kept.
DLearningResult RunOnline(const System& system, const OnlineOptions& online,
                          const DLearningOptions& options, const ProgressCallback& progress = {});

/// The learned D against the truth on a built-in system, where f is known:
/// D_true(x, u) = 2 x'P f(x, u) for the learned P, on held-out pairs: states
/// System::RandomStarts(count, seed) (in the start box, not the data), actions
/// uniform in |u_j| <= action_bound_j. Relative rms errors of D and of dD/du
/// (the truth's by central differences of f).
struct DTruthCheck {
  int samples = 0;
  double d_relative_rms = 0.0;     ///< rms(D - D_true) / rms(D_true)
  double grad_relative_rms = 0.0;  ///< rms |dD/du - dD_true/du| / rms |dD_true/du|
  double d_true_rms = 0.0;         ///< rms(D_true / |x|^2) [1/s], for scale
};
DTruthCheck CheckDAgainstTruth(const System& system, const DFunction& d,
                               const Eigen::VectorXd& action_bound, int count, std::uint64_t seed);

}  // namespace cwp
