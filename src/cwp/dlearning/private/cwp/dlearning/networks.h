#pragma once
// Internal (torch) side of d_learning.h: the networks behind Policy and DFunction.
#include <torch/types.h>

#include <Eigen/Core>
#include <filesystem>
#include <string>

#include "cwp/core/file_util.h"
#include "cwp/dlearning/d_learning.h"
#include "cwp/learn/mlp.h"

namespace cwp {

/// c(x) = u_max .* tanh((L x) ./ u_max + |xs| N_c(xs / |xs|)), xs = x ./ s_x: a
/// linear feedback L plus a perceptron of the direction of x scaled by |xs|, so
/// that below saturation c is homogeneous of degree 1, c(a x) = a c(x): a
/// decrease certified on the data's directions holds at every radius (for a
/// linear system exactly), and the policy has no offset or limit cycle near 0.
/// (Format cwp-policy-1, homogeneous = false: tanh(N_c(x ./ s_x) - N_c(0)).)
struct Policy::Impl {
  mutable Mlp net{nullptr};  // forward() of libtorch modules is not const
  int hidden = 0, layers = 0;
  Eigen::VectorXd x_scale;  ///< s_x (n)
  Eigen::VectorXd u_max;    ///< (m)
  Eigen::MatrixXd linear;   ///< L (m x n); zero for a plain network
  bool homogeneous = true;
  torch::Tensor x_scale_t, u_max_t, linear_t;  ///< linear_t = L' ./ u_max (n x m)
  void MakeTensors();
  /// Copies the (trained) linear_t back into `linear`.
  void SyncLinear();
  /// x: (N x n) -> u: (N x m), differentiable: u_max .* tanh(PreActivation(x)).
  torch::Tensor Forward(const torch::Tensor& x) const;
  /// The argument of the tanh, (L x) ./ u_max + |xs| N_c(xs / |xs|): the mean of
  /// a tanh-Gaussian policy built on this network (rl/offline_rl.h, CQL).
  torch::Tensor PreActivation(const torch::Tensor& x) const;
  std::shared_ptr<Impl> Clone() const;
};

/// D(x, u) = x'Qx + 2x'Ru for V(x) = x'Px (policy_evaluation.h), as tensors.
struct DFunction::Impl {
  QuadraticDFunction d;
  Eigen::MatrixXd P;
  DecreaseForm form = DecreaseForm::kNorm;
  torch::Tensor Q_t, R_t, P_t;  ///< (n x n), (n x m), (n x n)
  void MakeTensors();
  /// D(x, u): (N) for x (N x n), u (N x m), differentiable in u.
  torch::Tensor Forward(const torch::Tensor& x, const torch::Tensor& u) const;
  /// The decrease's denominator: |x|^2 (norm form) or V(x) (rate form), (N).
  torch::Tensor Denominator(const torch::Tensor& x) const;
};

/// Row-major copy of an Eigen matrix into a (rows x cols) double tensor.
torch::Tensor EigenToTensor(const Eigen::MatrixXd& m);
Eigen::MatrixXd TensorToEigen(const torch::Tensor& t);
/// Root mean square of each column, floored at max(1e-12, 1e-9 x the largest):
/// the input scales of the networks.
Eigen::VectorXd RmsPerColumn(const Eigen::MatrixXd& a);
/// Stages a module for `path` in `set` (torch::save to a unique temporary name,
/// fsynced; renamed at set.Commit()) and returns the file's SHA-256.
std::string SaveModule(const Mlp& net, const std::filesystem::path& path, FileSet& set);
/// Stages `path`, the TorchScript form of `policy` (torch.jit.load(path)(x) -> u
/// for x of shape (N, n) or (n), any floating dtype; u is float64), in `set`
/// and returns the file's SHA-256 (torchscript_export.cc).
std::string SavePolicyTorchScript(const Policy::Impl& policy, const std::filesystem::path& path,
                                  FileSet& set);

}  // namespace cwp
