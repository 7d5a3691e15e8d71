#pragma once
// Lyapunov evidence along closed-loop evaluation runs: the
// latent controllers record e = s(I) - s(I*) at every recorded step (the
// harness's Observation::feature), and V(e) = e'Pe with the P learned from the
// training data is evaluated along each run.
#include <Eigen/Core>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace cwp {

/// One evaluation run with its recorded latent errors (samples without one dropped).
struct LatentRun {
  std::string set;                    ///< "grid" | "random"
  std::vector<double> t;              ///< [s]
  std::vector<Eigen::VectorXd> e;     ///< latent error at t
  std::vector<Eigen::Vector3d> p, v;  ///< position [m] and command [m/s] at t
};

/// The runs of an evaluation.json that carry "feature" trajectories.
std::vector<LatentRun> LatentRuns(const nlohmann::json& evaluation);

/// Decrease of V along closed-loop runs, over pairs of samples spacing_s apart
/// (the training data's sample period, so the condition is the one the SDP
/// certified) whose first sample is above the noise floor |e| > floor.
struct ClosedLoopDecrease {
  int runs = 0;
  int pairs = 0;
  int decreasing = 0;                        ///< V(e_{k+1}) < V(e_k)
  int at_rate = 0;                           ///< (V(e_{k+1}) - V(e_k)) / dt <= -eta |e_k|^2
  int monotone_runs = 0;                     ///< runs whose every pair decreases
  double median_final_over_initial_v = 0.0;  ///< V at the last sample / V at the first
  nlohmann::json ToJson() const;
};
/// Runs of `set` ("grid", "random" or "" for all).
ClosedLoopDecrease MeasureDecrease(const std::vector<LatentRun>& runs, const Eigen::MatrixXd& P,
                                   double eta, double floor, double spacing_s,
                                   const std::string& set);

/// V(e) = e'Pe.
inline double QuadraticV(const Eigen::MatrixXd& P, const Eigen::VectorXd& e) {
  return e.dot(P * e);
}

}  // namespace cwp
