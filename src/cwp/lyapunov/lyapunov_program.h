#pragma once
// The Lyapunov program of Algorithm 1 (policy evaluation, first half), solved as
// a semidefinite program, either with the built-in dense primal-dual interior-point
// method (default) or with SDPA (LyapunovOptions::solver).
//
// Quadratic Lyapunov function V(x) = x'Px, theta_g = vec(P). The paper prints
//     min_{P in S_g, a}  w a - eta
//     s.t. -(V(x_{i+1}) - V(x_i)) - eta (t_{i+1} - t_i) |x_i|^2 >= 0,  F_g(P) <= a,
// which is scale-invariant and unbounded (P -> sP scales eta and a). The program
// solved here fixes the scale with lambda_max(P) <= 1 and takes
// F_g(P) = -lambda_min(P), i.e. a = -sigma:
//
//     maximize_{P = P' (n x n), eta, sigma}   eta / rho + w sigma
//     subject to  x_i'P x_i - x_{i+1}'P x_{i+1} >= eta dt_i |x_i|^2   (difference form)
//            or   -2 x_i'P xdot_i               >= eta |x_i|^2         (derivative form)
//                 P - sigma I >= 0          (psd)   sigma = lower bound on lambda_min(P)
//                 sigma >= 0                         (V >= 0; without it P -> -cI is
//                                                     unbounded on growing data)
//                 I - P       >= 0          (psd)   normalization lambda_max(P) <= 1
//
// for every consecutive pair (i, i+1) of every trajectory (difference form) or
// every sample (derivative form), dt_i = t_{i+1} - t_i [s]. rho [1/s] is the data's
// own rate scale, the median of |x_{i+1} - x_i| / (dt_i |x_i|) (|xdot_i| / |x_i|
// for the derivative form), so that eta/rho and
// sigma are both dimensionless and the weight w trades the certified decay rate
// against the conditioning of P. P in S_g (positive definite) iff sigma > 0.
// Samples with x_i = 0 (or |x_i| < min_state_norm) give no constraint.
// States are scaled by 1/rms(|x|) before the solve (the constraints are homogeneous
// of degree 2 in x, so the solution does not change) to keep the solver well conditioned,
// and the solver sees each decrease constraint divided by the positive factor
// rho dt_i |x_i|^2 (resp. rho |x_i|^2), i.e. as rate_i(P)/rho >= eta/rho, which does
// not change the feasible set but makes every row O(1).
//
// Solvers. Both solve exactly this program on the working set. SDPA forms the
// LP-block part of its Schur complement with a sparse single-threaded loop, which
// costs ~W m^2 scattered operations per iteration (W working rows, m = n(n+1)/2 + 2
// unknowns) and dominates for n >= 16 (n = 32, 30,000 samples: ~80 s). kDenseIpm is
// an HKM-direction Mehrotra predictor-corrector method whose LP Schur part is one
// dense rank-W update A' diag(x/z) A (BLAS-3 speed): the same problem in ~10 s.
// It converges to "pdOPT" (gap and primal infeasibility below sdpa_epsilon); when it
// stalls (less than 10x progress in 25 iterations, or a numerical failure) that
// working set is re-solved with SDPA (counted in solver_fallbacks) and
// solver_status is SDPA's phase.
//
// Large data sets are solved by constraint generation: the solver solves the program on
// a working set of constraints, the full set is checked, the most violated are
// added, until none is violated by more than generation_tolerance (in units of
// rho, i.e. rate_i/rho >= eta/rho - generation_tolerance). At that point the
// working-set optimum is optimal for the full program up to that tolerance.
//
// After the solve, eta is recomputed exactly from the returned P as the largest
// rate P certifies on the data: eta = min_i (V(x_i) - V(x_{i+1})) / (dt_i |x_i|^2).
// If the solver returns lambda_max(P) slightly above 1, P is divided by it (the program is
// homogeneous in P) so that k2 <= 1 holds exactly.
// certified = (solver status usable) and (eta > eta_tolerance * rho) and
// (lambda_min(P) > sigma_tolerance) and every sample satisfies the decrease at that
// eta with rate_i > eta_tolerance * rho (satisfied_fraction == 1).
//
// Exponential-attraction constants (Theorem 1 / Assumptions C.4, C.5):
//   k1 = lambda_min(P), k2 = lambda_max(P), dV/dt <= -eta |x|^2 <= -(eta/k2) V, so
//   |x(t)| <= alpha |x0| exp(-lambda t) with alpha = sqrt(k2/k1), lambda = eta/(2 k2).
#include <Eigen/Core>
#include <string>
#include <vector>

#include "cwp/core/dataset.h"

namespace cwp {

/// Which data the decrease constraint is written on.
enum class LyapunovForm {
  kDifference,  ///< consecutive samples: V(x_{i+1}) - V(x_i) (Algorithm 1)
  kDerivative,  ///< measured derivatives: dV/dt = 2 x'P xdot (model known)
};

/// Which SDP solver runs on each working set.
enum class LyapunovSolver {
  kDenseIpm,  ///< built-in dense interior-point method (fast for large n)
  kSdpa,      ///< SDPA (libsdpa); reference solver
};

struct LyapunovOptions {
  LyapunovForm form = LyapunovForm::kDifference;
  LyapunovSolver solver = LyapunovSolver::kDenseIpm;
  double w = 0.1;               ///< weight of sigma against eta/rho (dimensionless, >= 0)
  double eta_tolerance = 1e-6;  ///< certification margin on eta/rho (dimensionless, > 0)
  /// Margin on lambda_min(P) for P positive definite (lambda_max(P) <= 1, so this
  /// bounds the condition number by 1/sigma_tolerance; values near the SDPA accuracy
  /// are numerical noise, hence not below ~10 * sdpa_epsilon). In [0, 1).
  double sigma_tolerance = 1e-6;
  double sdpa_epsilon = 1e-7;     ///< SDPA epsilonStar and epsilonDash; dense IPM gap/feasibility
  int sdpa_max_iterations = 200;  ///< solver iteration cap per working-set solve
  int initial_working_set = 0;    ///< constraints in the first solve; 0: automatic
  int max_rounds = 30;            ///< constraint-generation rounds cap
  double generation_tolerance = 1e-6;  ///< max violation of rate_i/rho left by generation (> 0)
  double min_state_norm = 0.0;         ///< samples with |x_i| below this are excluded (noise floor)
  /// Also excluded: |x_i| below this fraction of the largest |x| in the data.
  /// Below ~1e-6 of the start, floating-point rounding of a learned policy
  /// (c(x) = N(x) - N(0) cancels) and any sensor noise dominate the decrease; the
  /// certificate then holds down to that radius. 0 disables it.
  double min_state_norm_relative = 1e-6;
  int num_threads = 0;  ///< SDPA threads (kSdpa only); 0: hardware concurrency
  /// Throws cwp::Error naming the first invalid field.
  void Validate() const;
};

/// Per-constraint result, in the data's original units.
struct LyapunovSampleMargin {
  int trajectory = 0;   ///< index into Dataset::trajectories
  int sample = 0;       ///< index i of the sample within the trajectory
  double rate = 0.0;    ///< (V(x_i) - V(x_{i+1})) / (dt_i |x_i|^2), or -2x'P xdot/|x|^2 [1/s]
  double margin = 0.0;  ///< V(x_i) - V(x_{i+1}) - eta dt_i |x_i|^2 (or derivative form)
};

struct LyapunovSummary {
  Eigen::MatrixXd P;        ///< (n x n) symmetric, lambda_max(P) <= 1 up to solver tolerance
  double eta = 0.0;         ///< certified rate on the data [1/s], recomputed from P
  double eta_solver = 0.0;  ///< eta as returned by the solver [1/s]
  double a = 0.0;           ///< paper's a = F_g(P) bound = -sigma
  double sigma = 0.0;       ///< lower bound on lambda_min(P) from the solve
  double rho = 0.0;         ///< data rate scale [1/s]
  double k1 = 0.0;          ///< lambda_min(P)
  double k2 = 0.0;          ///< lambda_max(P)
  double alpha = 0.0;       ///< overshoot sqrt(k2/k1) (0 when not certified)
  double lambda = 0.0;      ///< decay rate eta/(2 k2) [1/s] (0 when not certified)
  bool certified = false;
  double satisfied_fraction = 0.0;  ///< fraction of constraints with rate > eta_tolerance*rho
  std::string solver_status;        ///< phase of the last solve, e.g. "pdOPT"
  int num_constraints = 0;          ///< constraints in the full program
  int num_excluded = 0;             ///< samples excluded by the noise floor (StateNormFloor)
  double state_norm_floor = 0.0;    ///< that floor, in the data's units
  int working_set_size = 0;         ///< constraints in the last working-set solve
  int rounds = 0;                   ///< constraint-generation rounds
  int sdpa_iterations = 0;          ///< solver iterations summed over rounds
  int solver_fallbacks = 0;         ///< working sets the dense IPM left to SDPA
  double solve_seconds = 0.0;       ///< wall time of the whole solve
  std::vector<LyapunovSampleMargin> margins;
  /// Where the decrease fails: constraints with rate <= eta_tolerance * rho, and
  /// up to 10 of least rate (ascending), so a refusal says how many, how much and where.
  int num_violations = 0;
  std::vector<LyapunovSampleMargin> worst;

  /// One-line summary for progress output.
  std::string BriefReport() const;
};

/// Solves the program above on `data`. Throws cwp::Error for invalid options, for
/// data without any usable constraint, or for a derivative-form solve on data
/// without xdot. Never prints to stdout (SDPA is silenced; its std::cout
/// diagnostics are swallowed while it runs).
LyapunovSummary SolveLyapunov(const Dataset& data, const LyapunovOptions& options);

/// The noise floor on |x_i|: max(min_state_norm, min_state_norm_relative *
/// max_i |x_i|). Samples at or below it are excluded (D-learning uses it too).
double StateNormFloor(const Dataset& data, const LyapunovOptions& options);

/// V(x) = x'Px for each row of `x` (N x n). Returns (N).
Eigen::VectorXd EvaluateV(const Eigen::MatrixXd& P, const Eigen::MatrixXd& x);

}  // namespace cwp
