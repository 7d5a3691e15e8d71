#include "cwp/systems/lqr.h"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>

#include "cwp/core/error.h"

namespace cwp {

void Linearize(const System& system, Eigen::MatrixXd* A, Eigen::MatrixXd* B) {
  const int n = system.state_dim(), m = system.action_dim();
  const double h = 1e-6;
  A->resize(n, n);
  B->resize(n, m);
  const Eigen::VectorXd x0 = Eigen::VectorXd::Zero(n), u0 = Eigen::VectorXd::Zero(m);
  for (int k = 0; k < n; ++k) {
    Eigen::VectorXd e = Eigen::VectorXd::Zero(n);
    e(k) = h;
    A->col(k) = (system.Dynamics(x0 + e, u0) - system.Dynamics(x0 - e, u0)) / (2 * h);
  }
  for (int k = 0; k < m; ++k) {
    Eigen::VectorXd e = Eigen::VectorXd::Zero(m);
    e(k) = h;
    B->col(k) = (system.Dynamics(x0, u0 + e) - system.Dynamics(x0, u0 - e)) / (2 * h);
  }
}

Eigen::MatrixXd LinearizeController(const Controller& controller, int n) {
  const double h = 1e-6;
  const Eigen::VectorXd zero = Eigen::VectorXd::Zero(n);
  const int m = static_cast<int>(controller(zero).size());
  Eigen::MatrixXd K(m, n);
  for (int k = 0; k < n; ++k) {
    Eigen::VectorXd e = Eigen::VectorXd::Zero(n);
    e(k) = h;
    K.col(k) = (controller(zero + e) - controller(zero - e)) / (2 * h);
  }
  return K;
}

Eigen::MatrixXd SolveContinuousLyapunov(const Eigen::MatrixXd& A, const Eigen::MatrixXd& C) {
  const int n = static_cast<int>(A.rows());
  const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(n, n);
  // vec(A'X + XA) = (I kron A' + A' kron I) vec(X).
  Eigen::MatrixXd M = Eigen::MatrixXd::Zero(n * n, n * n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      M.block(i * n, j * n, n, n) += I(i, j) * A.transpose();
      M.block(i * n, j * n, n, n) += A(j, i) * I;
    }
  const Eigen::VectorXd c = Eigen::Map<const Eigen::VectorXd>(C.data(), n * n);
  const Eigen::VectorXd x = M.partialPivLu().solve(-c);
  Eigen::MatrixXd X = Eigen::Map<const Eigen::MatrixXd>(x.data(), n, n);
  return 0.5 * (X + X.transpose());
}

Eigen::MatrixXd SolveLqr(const Eigen::MatrixXd& A, const Eigen::MatrixXd& B,
                         const Eigen::MatrixXd& Q, const Eigen::MatrixXd& R,
                         const Eigen::MatrixXd& K0, Eigen::MatrixXd* S_out) {
  const Eigen::MatrixXd Ri = R.inverse();
  Eigen::MatrixXd K = K0;
  auto hurwitz = [](const Eigen::MatrixXd& M) { return M.eigenvalues().real().maxCoeff() < 0.0; };
  CWP_THROW_IF(!hurwitz(A - B * K), "LQR: the initial gain is not stabilizing");
  Eigen::MatrixXd S;
  for (int it = 0; it < 60; ++it) {
    const Eigen::MatrixXd Acl = A - B * K;
    S = SolveContinuousLyapunov(Acl, Q + K.transpose() * R * K);
    const Eigen::MatrixXd K_next = Ri * B.transpose() * S;
    const double change = (K_next - K).norm();
    K = K_next;
    if (change <= 1e-10 * std::max(1.0, K.norm())) {
      if (S_out) *S_out = S;
      return K;
    }
  }
  throw Error("LQR: Kleinman's iteration did not converge in 60 steps");
}

std::vector<ControllerComparison> CompareControllers(
    const System& system, const std::vector<std::pair<std::string, Controller>>& controllers,
    const std::vector<Eigen::VectorXd>& starts, const RolloutOptions& rollout) {
  RolloutOptions clean = rollout;
  clean.exploration_noise = 0.0;
  std::vector<ControllerComparison> out;
  for (const auto& [name, controller] : controllers) {
    const Dataset d = RolloutMany(system, controller, starts, clean, 1, name + "_");
    std::vector<ClosedLoopMetrics> metrics;
    std::vector<double> costs;
    for (const auto& tr : d.trajectories) {
      metrics.push_back(EvaluateTrajectory(tr));
      double cost = 0.0;
      for (int i = 0; i + 1 < tr.size(); ++i)
        cost += (tr.x.row(i).squaredNorm() + tr.u.row(i).squaredNorm()) * (tr.t(i + 1) - tr.t(i));
      costs.push_back(cost / std::max(tr.x.row(0).squaredNorm(), 1e-300));
    }
    ControllerComparison c;
    c.name = name;
    c.summary = Summarize(metrics);
    std::nth_element(costs.begin(), costs.begin() + costs.size() / 2, costs.end());
    c.median_cost = costs.empty() ? 0.0 : costs[costs.size() / 2];
    out.push_back(c);
  }
  return out;
}

std::vector<Eigen::VectorXd> ExtrapolationStarts(const System& system, int count,
                                                 std::uint64_t seed, double factor) {
  CWP_THROW_IF(!(factor > 1.0), "ExtrapolationStarts: factor must be > 1, got ", factor);
  Eigen::VectorXd half = Eigen::VectorXd::Zero(system.state_dim());
  for (const auto& g : system.GridStarts(64)) half = half.cwiseMax(g.cwiseAbs());
  std::vector<Eigen::VectorXd> starts = system.RandomStarts(count, seed);
  for (auto& x : starts) {
    const double s = (x.cwiseAbs().cwiseQuotient(half.cwiseMax(1e-12))).maxCoeff();
    x *= factor / std::max(s, 1e-12);
  }
  return starts;
}

}  // namespace cwp
