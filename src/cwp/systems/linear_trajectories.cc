#include "cwp/systems/linear_trajectories.h"

#include <random>
#include <string>

namespace cwp {

Eigen::MatrixXd ExpmRk4(const Eigen::MatrixXd& A, double dt) {
  const int steps = 200;
  const double h = dt / steps;
  Eigen::MatrixXd Phi = Eigen::MatrixXd::Identity(A.rows(), A.cols());
  for (int s = 0; s < steps; ++s) {
    const Eigen::MatrixXd k1 = A * Phi;
    const Eigen::MatrixXd k2 = A * (Phi + 0.5 * h * k1);
    const Eigen::MatrixXd k3 = A * (Phi + 0.5 * h * k2);
    const Eigen::MatrixXd k4 = A * (Phi + h * k3);
    Phi += h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4);
  }
  return Phi;
}

Dataset SampleLinearTrajectories(const Eigen::MatrixXd& A, int num_traj, int samples, double dt,
                                 std::uint64_t seed, bool with_xdot) {
  const int n = static_cast<int>(A.rows());
  const Eigen::MatrixXd Phi = ExpmRk4(A, dt);
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> normal;
  Dataset data;
  data.n = n;
  data.m = 0;
  data.has_xdot = with_xdot;
  for (int k = 0; k < num_traj; ++k) {
    Trajectory tr;
    tr.label = "traj" + std::to_string(k);
    tr.t.resize(samples);
    tr.x.resize(samples, n);
    tr.u.resize(samples, 0);
    Eigen::VectorXd x(n);
    for (int j = 0; j < n; ++j) x(j) = normal(rng);
    x.normalize();
    for (int i = 0; i < samples; ++i) {
      tr.t(i) = i * dt;
      tr.x.row(i) = x.transpose();
      x = Phi * x;
    }
    if (with_xdot) tr.xdot = tr.x * A.transpose();
    data.trajectories.push_back(std::move(tr));
  }
  return data;
}

}  // namespace cwp
