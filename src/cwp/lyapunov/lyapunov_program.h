#pragma once
// The Lyapunov program of Algorithm 1 (policy evaluation, first half), solved as
// a semidefinite program with SDPA.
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
//                 I - P       >= 0          (psd)   normalization lambda_max(P) <= 1
//
// for every consecutive pair (i, i+1) of every trajectory (difference form) or
// every sample (derivative form), dt_i = t_{i+1} - t_i [s]. rho [1/s] is the data's
// own rate scale, the median of |x_{i+1} - x_i| / (dt_i |x_i|), so that eta/rho and
// sigma are both dimensionless and the weight w trades the certified decay rate
// against the conditioning of P. P in S_g (positive definite) iff sigma > 0.
// States are scaled by 1/rms(|x|) before the solve (the constraints are homogeneous
// of degree 2 in x, so the solution does not change) to keep SDPA well conditioned.
//
// Large data sets are solved by constraint generation: SDPA solves the program on
// a working set of constraints, the full set is checked, the most violated are
// added, until none is violated by more than the tolerance. At that point the
// working-set optimum is optimal for the full program.
//
// After the solve, eta is recomputed exactly from the returned P as the largest
// rate P certifies on the data: eta = min_i (V(x_i) - V(x_{i+1})) / (dt_i |x_i|^2).
// certified = (eta > eta_tolerance * rho) and (lambda_min(P) > 0 with margin) and
// every sample satisfies the decrease at that eta.
//
// Exponential-attraction constants (Theorem 1 / Assumptions C.4, C.5):
//   k1 = lambda_min(P), k2 = lambda_max(P), dV/dt <= -eta |x|^2 <= -(eta/k2) V, so
//   |x(t)| <= alpha |x0| exp(-lambda t) with alpha = sqrt(k2/k1), lambda = eta/(2 k2).
#include <string>
#include <vector>

#include <Eigen/Core>

#include "cwp/core/dataset.h"

namespace cwp {

/// Which data the decrease constraint is written on.
enum class LyapunovForm {
  kDifference,  ///< consecutive samples: V(x_{i+1}) - V(x_i) (Algorithm 1)
  kDerivative,  ///< measured derivatives: dV/dt = 2 x'P xdot (model known)
};

struct LyapunovOptions {
  LyapunovForm form = LyapunovForm::kDifference;
  double w = 0.01;                 ///< weight of sigma against eta/rho (dimensionless, >= 0)
  double eta_tolerance = 1e-6;     ///< certification margin on eta/rho (dimensionless, > 0)
  double sigma_tolerance = 1e-9;   ///< margin on lambda_min(P) for P positive definite
  double sdpa_epsilon = 1e-7;      ///< SDPA epsilonStar and epsilonDash
  int sdpa_max_iterations = 200;   ///< SDPA iteration cap per solve
  int initial_working_set = 0;     ///< constraints in the first SDPA solve; 0: automatic
  int max_rounds = 30;             ///< constraint-generation rounds cap
  double min_state_norm = 0.0;     ///< samples with |x_i| below this are excluded (noise floor)
  int num_threads = 0;             ///< SDPA threads; 0: hardware concurrency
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
  double eta_solver = 0.0;  ///< eta as returned by SDPA [1/s]
  double a = 0.0;           ///< paper's a = F_g(P) bound = -sigma
  double sigma = 0.0;       ///< lower bound on lambda_min(P) from the solve
  double rho = 0.0;         ///< data rate scale [1/s]
  double k1 = 0.0;          ///< lambda_min(P)
  double k2 = 0.0;          ///< lambda_max(P)
  double alpha = 0.0;       ///< overshoot sqrt(k2/k1) (0 when not certified)
  double lambda = 0.0;      ///< decay rate eta/(2 k2) [1/s] (0 when not certified)
  bool certified = false;
  double satisfied_fraction = 0.0;  ///< fraction of constraints with rate > eta_tolerance*rho
  std::string solver_status;        ///< SDPA phase of the last solve, e.g. "pdOPT"
  int num_constraints = 0;          ///< constraints in the full program
  int num_excluded = 0;             ///< samples excluded by min_state_norm
  int working_set_size = 0;         ///< constraints in the last SDPA solve
  int rounds = 0;                   ///< constraint-generation rounds
  int sdpa_iterations = 0;          ///< SDPA iterations summed over rounds
  double solve_seconds = 0.0;       ///< wall time of the whole solve
  std::vector<LyapunovSampleMargin> margins;

  /// One-line summary for progress output.
  std::string BriefReport() const;
};

/// Solves the program above on `data`. Throws cwp::Error for invalid options, for
/// data without any usable constraint, or for a derivative-form solve on data
/// without xdot. Never prints to stdout (SDPA is silenced).
LyapunovSummary SolveLyapunov(const Dataset& data, const LyapunovOptions& options);

/// V(x) = x'Px for each row of `x` (N x n). Returns (N).
Eigen::VectorXd EvaluateV(const Eigen::MatrixXd& P, const Eigen::MatrixXd& x);

}  // namespace cwp
