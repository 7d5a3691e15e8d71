#pragma once
// Internal (torch) side of d_learning.h: the networks behind Policy and DFunction.
#include <filesystem>

#include <Eigen/Core>
#include <torch/types.h>

#include "cwp/dlearning/d_learning.h"
#include "cwp/learn/mlp.h"

namespace cwp {

/// c(x) = u_max .* tanh(N_c(x / s_x) - N_c(0)).
struct Policy::Impl {
  mutable Mlp net{nullptr};  // forward() of libtorch modules is not const
  int hidden = 0, layers = 0;
  Eigen::VectorXd x_scale;  ///< s_x (n)
  Eigen::VectorXd u_max;    ///< (m)
  torch::Tensor x_scale_t, u_max_t;
  void MakeTensors();
  /// x: (N x n) -> u: (N x m), differentiable.
  torch::Tensor Forward(const torch::Tensor& x) const;
  std::shared_ptr<Impl> Clone() const;
};

/// D(x, u) = |x|^2 * y_scale * N_D(xs/|xs|, (u/s_u)/|xs|, |xs|), xs = x / s_x.
struct DFunction::Impl {
  mutable Mlp net{nullptr};  // forward() of libtorch modules is not const
  int hidden = 0, layers = 0;
  Eigen::VectorXd x_scale, u_scale;
  double y_scale = 1.0;     ///< [1/s]: N_D is D / (|x|^2 y_scale)
  torch::Tensor x_scale_t, u_scale_t;
  void MakeTensors();
  /// Dimensionless N_D(x, u): (N) for x (N x n), u (N x m), differentiable.
  torch::Tensor Normalized(const torch::Tensor& x, const torch::Tensor& u) const;
};

/// Row-major copy of an Eigen matrix into a (rows x cols) double tensor.
torch::Tensor EigenToTensor(const Eigen::MatrixXd& m);
Eigen::MatrixXd TensorToEigen(const torch::Tensor& t);
/// Root mean square of each column, floored at max(1e-12, 1e-9 x the largest):
/// the input scales of the networks.
Eigen::VectorXd RmsPerColumn(const Eigen::MatrixXd& a);
/// Saves a module to `path` atomically (torch::save to a temporary name, then rename).
void SaveModule(const Mlp& net, const std::filesystem::path& path);

}  // namespace cwp
