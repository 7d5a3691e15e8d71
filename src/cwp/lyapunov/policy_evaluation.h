#pragma once
// Joint policy evaluation (paper eq. optimizationmm): V(x) = x'Px and the
// D-function D(x, u) ~ dV/dt along f(x, u) learned together from the data of
// every policy so far, with the decrease required of D at the evaluated
// policy's own action, D(x_j, c_k(x_j)) <= -eta |x_j|^2. V need not decrease
// along the logged (exploratory) pairs; D must explain them.
//
// D in the paper's form D = theta_d' phi(x, u) with the fixed basis
//     phi(x, u) = (x x' [quadratic in x], x u' [bilinear in x, u]),
//     D(x, u) = x'Q x + 2 x'R u,   Q = Q' (n x n), R (n x m),
// which holds exactly for every linear system xdot = A x + B u (Q = A'P + PA,
// R = PB) and to first order for any control-affine one. Every constraint is
// then linear in (P, Q, R, eta), and the evaluation is convex.
//
// How it is solved (docs/policy-evaluation.md has the equations and the why):
//  1. Fit. For a quadratic V the measured derivative over a pair of samples is
//     exactly the derivative at the midpoint of the chord,
//         Vdot_i = (V(x_{i+1}) - V(x_i)) / dt_i = 2 m_i'P d_i / dt_i,
//         m_i = (x_i + x_{i+1}) / 2,  d_i = x_{i+1} - x_i,
//     so D is fitted at (m_i, u_i). theta = (Q, R) minimizing the weighted least
//     squares  sum_i (D(m_i, u_i) - Vdot_i)^2 / |m_i|^2 + ridge |theta|^2  over all
//     pairs is a linear map of P: theta(P) = T svec(P). (The paper bounds the
//     worst residual, |D - Vdot| <= b with b minimized; least squares is the
//     same fit in the 2-norm, needs no weight w_2, and is the maximum-likelihood
//     fit under additive state noise, for which var(Vdot_i) grows as |m_i|^2.)
//     The ridge weight is chosen by cross-validation over trajectories.
//  2. Decrease. With theta = T p, D(x_j, c_k(x_j)) <= -eta |x_j|^2 is linear in
//     p = svec(P): the rows of the shared normalized program (row_program.h),
//         maximize eta/rho + w sigma  s.t.  -D_P(x_j, c_k(x_j)) / |x_j|^2 >= eta,
//                                           sigma I <= P <= I,
//     one convex SDP (the paper's F_g(P) <= a with a = -sigma, as in the strict
//     program). The rate form (DecreaseForm::kRate) asks D <= -eta V instead;
//     it is quasi-convex and solved by bisection on eta, which may be negative
//     (then P is the V that grows slowest under the policy: a useful V to improve
//     an unstable policy against, where the norm form collapses to P ~ 0). Of the
//     feasible V with eta > 0 found on the way, the one kept is the one whose bound
//     |x(t)| <= sqrt(k2/k1) |x0| exp(-eta t / 2) reaches 2% soonest.
// After the solve eta is recomputed exactly from P and the fitted D; it is the
// certified rate of the learned D-function on the data's states, never the
// solver's value. b is the fit's worst residual |D - Vdot| / |m|^2 [1/s].
#include <Eigen/Core>
#include <functional>
#include <string>
#include <vector>

#include "cwp/core/dataset.h"
#include "cwp/lyapunov/lyapunov_program.h"

namespace cwp {

/// Which decrease the evaluation certifies (and policy improvement maximizes).
enum class DecreaseForm {
  kNorm,  ///< D(x, c(x)) <= -eta |x|^2 (the paper's W = eta |x|^2)
  kRate,  ///< D(x, c(x)) <= -eta V(x): V(t) <= V(0) exp(-eta t)
};

struct PolicyEvaluationOptions {
  /// Normalization weight w, solver and its tolerances, and the noise floor
  /// (min_state_norm, min_state_norm_relative) of the strict program.
  LyapunovOptions lyapunov;
  DecreaseForm form = DecreaseForm::kNorm;
  /// Tikhonov weight of the D fit relative to the mean diagonal of its Gram
  /// matrix; < 0: chosen by cross-validation over trajectories (cv_folds).
  double ridge = -1.0;
  int cv_folds = 5;  ///< >= 2
  /// Every holdout_every-th trajectory (indices holdout_every-1, 2 holdout_every-1,
  /// ...) is left out of the fit and of the decrease rows, and reported as
  /// held-out evidence; 0: none. Needs at least holdout_every trajectories.
  int holdout_every = 5;
  int bisection_steps = 8;  ///< rate form: bisection steps on eta (bracket / 256)
  void Validate() const;    ///< throws cwp::Error naming the field
};

/// D(x, u) = x'Q x + 2 x'R u.
struct QuadraticDFunction {
  Eigen::MatrixXd Q;  ///< (n x n) symmetric [1/s]
  Eigen::MatrixXd R;  ///< (n x m) [1/s per unit of u]
  /// D for rows of x (N x n) and u (N x m): (N).
  Eigen::VectorXd Evaluate(const Eigen::MatrixXd& x, const Eigen::MatrixXd& u) const;
  /// dD/du = 2 R'x for rows of x (N x n): (N x m).
  Eigen::MatrixXd GradientU(const Eigen::MatrixXd& x) const;
};

/// A state where the decrease fails, or the least decrease.
struct DecreaseSample {
  int trajectory = 0;  ///< index into Dataset::trajectories
  int sample = 0;      ///< index of x_j within it
  double t = 0.0;      ///< [s]
  double rate = 0.0;   ///< -D(x_j, c(x_j)) / |x_j|^2 (norm) or / V(x_j) (rate) [1/s]
};

struct PolicyEvaluation {
  DecreaseForm form = DecreaseForm::kNorm;
  Eigen::MatrixXd P;         ///< (n x n), lambda_max(P) <= 1
  QuadraticDFunction d;      ///< D for this P
  double eta = 0.0;          ///< certified rate in `form` [1/s]: min_j rate_j
  double eta_norm = 0.0;     ///< min_j -D_j / |x_j|^2 [1/s]
  double eta_rate = 0.0;     ///< min_j -D_j / V(x_j) [1/s]
  double median_rate = 0.0;  ///< median_j rate_j in `form` [1/s]: the typical decrease
  double sigma = 0.0, rho = 0.0, k1 = 0.0, k2 = 0.0;
  double alpha = 0.0, lambda = 0.0;  ///< |x(t)| <= alpha |x0| exp(-lambda t) (0 if not certified)
  /// The time by which that bound guarantees |x(t)| <= 2% |x0|: ln(alpha / 0.02) /
  /// lambda [s] (inf if not certified). Unlike eta alone it charges a V that buys
  /// its rate with an ill-conditioned P.
  double settling_bound_s = 0.0;
  bool certified = false;
  double satisfied_fraction = 0.0;    ///< states with rate_j > eta_tolerance * rho
  int num_violations = 0;             ///< states with rate_j <= eta_tolerance * rho
  std::vector<DecreaseSample> worst;  ///< up to 10 states of least rate, ascending
  /// Where not every state decreases: the largest sublevel set {x : V_r(x) < c}
  /// of the data's states on which D certifies the decrease (for a V_r re-solved
  /// on that set, up to 2 rounds). region_fraction is the share of the states in
  /// it (1 when certified everywhere, 0 when no such set holds n + 1 states).
  double region_fraction = 0.0;
  double region_level = 0.0;             ///< c / max_j V_r(x_j) (1 when certified everywhere)
  double region_eta = 0.0;               ///< min rate inside [1/s]
  double region_settling_bound_s = 0.0;  ///< settling_bound_s of the region's certificate
  Eigen::MatrixXd region_P;              ///< V_r
  QuadraticDFunction region_d;           ///< D for V_r
  std::vector<int> region_states;        ///< rows of PolicyEvaluator::states() inside
  double b = 0.0;         ///< max_i |D(m_i,u_i) - Vdot_i| / |m_i|^2, fitted pairs [1/s]
  double b_rms = 0.0;     ///< rms of the same [1/s]
  double vdot_rms = 0.0;  ///< rms of Vdot_i / |m_i|^2, for scale [1/s]
  double b_heldout = -1.0, b_rms_heldout = -1.0;  ///< on held-out pairs (-1: none)
  double heldout_satisfied_fraction = -1.0;       ///< decrease at eta on held-out states (-1: none)
  int num_pairs = 0, num_heldout_pairs = 0, num_states = 0, num_heldout_states = 0;
  int num_excluded = 0;  ///< pairs with |m_i| or |x_i| at or below the floor
  double state_norm_floor = 0.0;
  double ridge = 0.0;    ///< the Tikhonov weight used (relative)
  double cv_rms = -1.0;  ///< cross-validated rms residual of the fit at P = I (-1: not run)
  /// rms of the actions not explained by a linear function of x, over the rms of
  /// the actions (0: every action is a function of x, D's dependence on u is not
  /// identified by the data; ~1: rich exploration).
  double action_excitation = 0.0;
  std::string solver_status;
  int rounds = 0, iterations = 0, fallbacks = 0, solves = 0;
  double seconds = 0.0;
  std::string BriefReport() const;
};

/// u = c(x) for the rows of x (N x n): (N x m).
using PolicyFunction = std::function<Eigen::MatrixXd(const Eigen::MatrixXd&)>;

/// The fit of step 1 depends on the data only; Evaluate adds the decrease rows
/// of one policy. Construct once per data set, evaluate every policy c_k on it.
class PolicyEvaluator {
 public:
  /// Throws cwp::Error for invalid options, data without actions, or fewer than
  /// 2 usable pairs.
  PolicyEvaluator(const Dataset& data, const PolicyEvaluationOptions& options);
  PolicyEvaluation Evaluate(const PolicyFunction& policy) const;

  /// States x_j of the decrease rows (fitted trajectories), (J x n).
  const Eigen::MatrixXd& states() const { return states_x_; }
  const Eigen::MatrixXd& heldout_states() const { return heldout_x_; }
  /// The fitted pairs: midpoints m_i (N x n), actions u_i (N x m), Vdot_i(P = I).
  const Eigen::MatrixXd& midpoints() const { return mid_; }
  const Eigen::MatrixXd& pair_actions() const { return act_; }
  /// First states x_i of the fitted pairs (N x n).
  const Eigen::MatrixXd& pair_states() const { return pair_x_; }
  /// Measured Vdot_i = 2 m_i'P d_i / dt_i of the fitted pairs for this P: (N).
  Eigen::VectorXd MeasuredVdot(const Eigen::MatrixXd& P) const;
  /// D of this P (the fit theta = T svec(P)).
  QuadraticDFunction DFor(const Eigen::MatrixXd& P) const;
  double ridge() const { return ridge_; }
  double state_norm_floor() const { return floor_; }

 private:
  struct PairSet {
    Eigen::MatrixXd mid, d, u, x;  // (N x n), (N x n), (N x m), (N x n)
    Eigen::VectorXd dt;
    std::vector<int> traj, sample;
  };
  PairSet CollectPairs(const Dataset& data, bool heldout) const;
  Eigen::MatrixXd Features(const Eigen::MatrixXd& x, const Eigen::MatrixXd& u) const;  // scaled phi
  Eigen::MatrixXd VdotFeatures(const PairSet& p) const;  // rows: psi_i with psi_i'p = Vdot_i
  void Residuals(const PairSet& p, const Eigen::MatrixXd& P, double* max_rel, double* rms_rel,
                 double* vdot_rms) const;
  // Evaluate's parts: the rates at every state under out.P and out.d (eta,
  // violations, the worst states; returns the rate of each state), and the fit's
  // residuals with the held-out pairs' and states' evidence.
  Eigen::VectorXd MeasureRates(const Eigen::MatrixXd& U, double rate_floor,
                               PolicyEvaluation& out) const;
  void HeldOutEvidence(const PolicyFunction& policy, double rate_floor,
                       PolicyEvaluation& out) const;

  PolicyEvaluationOptions o_;
  int n_ = 0, m_ = 0, holdout_every_ = 0;
  double floor_ = 0.0, x_scale_ = 1.0, rho_ = 0.0, ridge_ = 0.0, cv_rms_ = -1.0;
  double excitation_ = 0.0;
  Eigen::VectorXd u_scale_;
  PairSet fit_, held_;
  int num_excluded_ = 0;
  bool cut_lost_tails_ = false;
  Eigen::MatrixXd T_;  // (L x np): theta_scaled = T p
  Eigen::MatrixXd mid_, act_, pair_x_;
  Eigen::MatrixXd states_x_, heldout_x_;
  std::vector<int> state_traj_, state_sample_;
  std::vector<double> state_t_;
};

/// One-shot form of PolicyEvaluator(data, options).Evaluate(policy).
PolicyEvaluation EvaluatePolicy(const Dataset& data, const PolicyFunction& policy,
                                const PolicyEvaluationOptions& options);

const char* DecreaseFormName(DecreaseForm form);
/// "norm" or "rate"; throws cwp::Error otherwise.
DecreaseForm ParseDecreaseForm(const std::string& name);

}  // namespace cwp
