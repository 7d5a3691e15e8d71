#pragma once
// Reference controllers and closed-loop comparisons on the built-in systems:
// the linearization at the equilibrium, the continuous-time LQR optimum of a
// quadratic cost on it, and flying several controllers from the same starts.
#include <Eigen/Core>
#include <string>
#include <vector>

#include "cwp/systems/system.h"

namespace cwp {

/// A = df/dx, B = df/du at (x, u) = (0, 0), by central differences (step 1e-6).
void Linearize(const System& system, Eigen::MatrixXd* A, Eigen::MatrixXd* B);
/// K = dc/dx at x = 0 of a controller (m x n), by central differences.
Eigen::MatrixXd LinearizeController(const Controller& controller, int n);

/// The LQR optimum of J = int_0^inf x'Qx + u'Ru dt for xdot = Ax + Bu: u = -K x
/// with K = R^-1 B'S and S the stabilizing solution of the algebraic Riccati
/// equation A'S + SA - S B R^-1 B'S + Q = 0, by Kleinman's Newton iteration from a
/// stabilizing gain K0 (u = -K0 x). Throws cwp::Error if K0 is not stabilizing or
/// the iteration does not converge (|dK| <= 1e-10 |K| within 60 steps).
Eigen::MatrixXd SolveLqr(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                         const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                         const Eigen::MatrixXd& K0, Eigen::MatrixXd* S = nullptr);

/// The solution X of A'X + XA + C = 0 (A Hurwitz), by the Kronecker form (n <= ~30).
Eigen::MatrixXd SolveContinuousLyapunov(const Eigen::MatrixXd& A, const Eigen::MatrixXd& C);

/// Closed-loop statistics of one controller over a set of starts.
struct ControllerComparison {
  std::string name;
  ClosedLoopSummary summary;  ///< 2% settling, converged fraction, ...
  double median_cost = 0.0;   ///< median over starts of sum_i (|x_i|^2 + |u_i|^2) dt_i / |x0|^2 [s]
};

/// Flies each controller (name, law) from every start with `rollout` (no
/// exploration) and summarizes.
std::vector<ControllerComparison> CompareControllers(
    const System& system, const std::vector<std::pair<std::string, Controller>>& controllers,
    const std::vector<Eigen::VectorXd>& starts, const RolloutOptions& rollout);

/// Starts outside the training box: `count` random starts of System::RandomStarts
/// (seed) scaled radially onto the boundary of the box enlarged by `factor` > 1
/// (the box's half extents read off GridStarts).
std::vector<Eigen::VectorXd> ExtrapolationStarts(const System& system, int count,
                                                 std::uint64_t seed, double factor);

}  // namespace cwp
