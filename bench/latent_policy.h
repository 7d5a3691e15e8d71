#pragma once
// Shared by the benchmarks of the control step: a 32-dimensional D-learning
// policy trained on a synthetic stable closed loop (its weights do not change
// the cost of evaluating it).
#include <random>
#include <string>

#include "cwp/dlearning/d_learning.h"

namespace cwp::bench {

inline const cwp::Policy& LatentPolicy() {
  static const cwp::Policy policy = [] {
    cwp::Dataset d;
    d.n = 32;
    d.m = 3;
    std::mt19937_64 rng(5);
    std::normal_distribution<double> g(0.0, 1.0);
    for (int k = 0; k < 24; ++k) {
      cwp::Trajectory t;
      t.label = "lin" + std::to_string(k);
      Eigen::VectorXd x(32);
      for (int i = 0; i < 32; ++i) x(i) = g(rng);
      x /= x.norm();
      t.t.resize(40);
      t.x.resize(40, 32);
      t.u.resize(40, 3);
      for (int j = 0; j < 40; ++j) {
        const Eigen::Vector3d u = -x.head<3>();
        t.t(j) = 0.1 * j;
        t.x.row(j) = x.transpose();
        t.u.row(j) = u.transpose();
        for (int s = 0; s < 10; ++s) {
          Eigen::VectorXd dx = -0.5 * x;
          dx.head<3>() += u;
          x += 0.01 * dx;
        }
      }
      d.trajectories.push_back(t);
    }
    cwp::DLearningOptions o;
    o.bc_steps = 50;
    o.policy_steps = 20;
    o.max_iterations = 1;
    // One SDP per evaluation instead of the rate form's bisection: the policy's
    // weights do not matter here, only its shape.
    o.evaluation.form = cwp::DecreaseForm::kNorm;
    o.evaluation.holdout_every = 0;
    return cwp::RunOffline(d, o).policy;
  }();
  return policy;
}

}  // namespace cwp::bench
