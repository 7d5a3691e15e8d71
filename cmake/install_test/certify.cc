// Certifies xdot = A x (A = [[-1, 2], [-2, -1]], eigenvalues -1 +- 2i) from 20
// sampled trajectories with cwp's Lyapunov program, and prints the certificate.
// The known answer: the flow contracts |x|^2 by exp(-2 t) in every direction, so
// with lambda_max(P) <= 1 the best sample rate is that of P = I,
// eta = (1 - exp(-2 dt)) / dt = 1.9033 1/s at dt = 0.05 s (no P does better: the
// trace of -(A'P + PA) is 2 tr P <= 4). Exit 0 when certified with that eta.
#include <cmath>
#include <cstdio>

#include "cwp/lyapunov/lyapunov_program.h"
#include "cwp/systems/linear_trajectories.h"
#include "cwp/version.h"

int main() {
  Eigen::Matrix2d A;
  A << -1, 2, -2, -1;
  const cwp::Dataset data = cwp::SampleLinearTrajectories(A, 20, 50, /*dt=*/0.05, /*seed=*/1);
  const cwp::LyapunovSummary s = cwp::SolveLyapunov(data, cwp::LyapunovOptions{});
  std::printf("%s: certified %d, eta %.4f 1/s, P = [%.4f %.4f; %.4f %.4f]\n", cwp::kProgram,
              s.certified ? 1 : 0, s.eta, s.P(0, 0), s.P(0, 1), s.P(1, 0), s.P(1, 1));
  const double dt = 0.05, eta_known = (1.0 - std::exp(-2.0 * dt)) / dt;
  return s.certified && std::abs(s.eta - eta_known) < 1e-3 ? 0 : 1;
}
