#pragma once
// Exact sampled trajectories of an autonomous linear system xdot = A x: golden
// data for the Lyapunov program's tests and benchmarks.
#include <Eigen/Core>
#include <cstdint>

#include "cwp/core/dataset.h"

namespace cwp {

/// exp(A dt) by 200 RK4 steps on the identity (error ~ (|A| dt / 200)^4).
Eigen::MatrixXd ExpmRk4(const Eigen::MatrixXd& A, double dt);

/// `num_traj` trajectories of xdot = A x (n = A.rows(), m = 0) from seeded random
/// starts on the unit sphere, `samples` samples each, every dt [s]; xdot = A x is
/// recorded when `with_xdot`.
Dataset SampleLinearTrajectories(const Eigen::MatrixXd& A, int num_traj, int samples, double dt,
                                 std::uint64_t seed, bool with_xdot = true);

}  // namespace cwp
