#pragma once
// The policy improvement's loss and its gradient in one hand-written pass
// (OpenBLAS for the products, Eigen for the rest), and the Adam steps on it.
// Internal to cwp_dlearning: ImprovePolicy (d_learning.cc) runs it in place of
// a libtorch autograd tape, whose per-operation dispatch was half of each
// step's time at the default shapes (docs/d-learning.md, "Speed").
#include <Eigen/Core>
#include <cstdint>
#include <random>
#include <vector>

#include "cwp/dlearning/networks.h"

namespace cwp {

using RowMatrixXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

/// The data and constants of one improvement: for the states x_i, the decrease
/// q_i = -D(x_i, c(x_i)) / den_i / q_scale is pushed above q_target, and c
/// kept within trust_region r_i of u_ref and support r_i of u_c0 (in units of
/// u_max; support <= 0: no such bound). See ImprovePolicy in d_learning.cc.
struct ImprovementData {
  RowMatrixXd x;            ///< states (N x n)
  RowMatrixXd u_ref, u_c0;  ///< c_k(x) and c_0(x) (N x m)
  Eigen::VectorXd den;      ///< |x|^2 or V(x), floored (N)
  Eigen::VectorXd radius;   ///< trust-region radius profile r_i (N)
  Eigen::MatrixXd Q, R;     ///< D's blocks (n x n), (n x m)
  double q_scale = 1.0, q_target = 0.0;
  double trust_region = 0.0, support = 0.0;
  double trust_weight = 0.0, mean_weight = 0.0, softmin_temperature = 1.0;
};

/// The loss of ImprovePolicy as a function of the policy's parameters, all in
/// one flat vector: the perceptron's layers (weight out x in row-major, then
/// bias) in order, then linear_t (n x m row-major).
class ImprovementLoss {
 public:
  /// Takes the architecture and the fixed parts (x_scale, u_max, homogeneous)
  /// from `policy`; `data` must match its dimensions.
  ImprovementLoss(const Policy::Impl& policy, ImprovementData data);

  /// The policy's current parameters, flattened (the layout above).
  static Eigen::VectorXd Flatten(const Policy::Impl& policy);
  /// Writes `theta` back into the policy's tensors (net and linear_t).
  static void Unflatten(const Eigen::VectorXd& theta, Policy::Impl* policy);

  int num_parameters() const { return num_parameters_; }
  int num_states() const { return static_cast<int>(data_.x.rows()); }

  /// The loss on the rows `idx[0..len)` of the data at parameters `theta`;
  /// writes its gradient into `grad` (resized to num_parameters()).
  double Evaluate(const Eigen::VectorXd& theta, const int64_t* idx, int len, Eigen::VectorXd* grad);

 private:
  struct Layer {
    int in, out, weight, bias;  ///< sizes and offsets into theta
  };
  void Gather(const int64_t* idx, int len);
  double LossAndActionGradient(const int64_t* idx, int len);
  void Perceptron(const Eigen::VectorXd& theta, const double* input, int rows,
                  std::vector<RowMatrixXd>* act);
  void PerceptronBackward(const Eigen::VectorXd& theta, const double* input, int rows,
                          const std::vector<RowMatrixXd>& act, const RowMatrixXd& d_out,
                          double beta, Eigen::VectorXd* grad);

  ImprovementData data_;
  Eigen::RowVectorXd x_scale_, u_max_;
  bool homogeneous_;
  std::vector<Layer> layers_;
  int linear_offset_ = 0, num_parameters_ = 0;
  // Per-batch work buffers (B rows), kept between calls.
  RowMatrixXd xb_, input_, pre_, u_, du_, xr_;
  Eigen::VectorXd r_;
  std::vector<RowMatrixXd> act_;    ///< each layer's output (after ReLU but the last)
  std::vector<RowMatrixXd> d_act_;  ///< the backward pass's gradients of act_
  RowMatrixXd zero_in_, d_zero_;
  std::vector<RowMatrixXd> zero_act_;
};

/// Adam as libtorch's torch::optim::Adam computes it (betas 0.9, 0.999, eps
/// 1e-8, no weight decay), on a flat parameter vector.
class FlatAdam {
 public:
  FlatAdam(int size, double learning_rate);
  void Step(const Eigen::VectorXd& grad, Eigen::VectorXd* theta);

 private:
  double lr_;
  int t_ = 0;
  Eigen::VectorXd m_, v_;
};

}  // namespace cwp
