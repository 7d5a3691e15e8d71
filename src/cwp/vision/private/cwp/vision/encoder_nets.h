#pragma once
// The metric-learning networks of the paper's appendix "Details of Feature
// Extraction" (after Felton et al., ICRA 2023), in libtorch. Internal to
// cwp_vision: this header includes torch.
//
//  psi: image -> R^d, a ResNet-18 (basic blocks [2, 2, 2, 2]) for one-channel
//       input: conv 7x7/2 + BN + ReLU + max-pool 3x3/2, four stages of two basic
//       blocks with 64 w, 128 w, 256 w, 512 w channels (w the width multiplier,
//       stride 2 from the second stage on), global average pooling, linear to d.
//  phi: position [normalized] -> R^d, a perceptron with ReLU hidden layers.
// Float32 throughout (the control loop's precision).
#include <torch/nn/cloneable.h>
#include <torch/nn/module.h>
#include <torch/nn/modules/batchnorm.h>
#include <torch/nn/modules/container/sequential.h>
#include <torch/nn/modules/conv.h>
#include <torch/nn/modules/linear.h>
#include <torch/types.h>

#include <cstdint>
#include <vector>

#include "cwp/vision/fused_encoder.h"

namespace cwp {

class DataParallelGroup;

class BasicBlockImpl : public torch::nn::Module {
 public:
  BasicBlockImpl(int in_channels, int out_channels, int stride);
  torch::Tensor forward(const torch::Tensor& x);
  /// Folds each BatchNorm (running statistics) into its convolution; forward then
  /// skips the BatchNorm layers. For inference only (training would not update
  /// the folded copies).
  void FuseBatchNorm();
  /// conv1, conv2 and the downsample with their BatchNorms folded (plain floats).
  FoldedResNet::Block FoldedLayers() const;
  /// In training mode, BatchNorm over the whole batch of `group`'s processes
  /// (SyncBatchNorm, learn/data_parallel.h); nullptr: over this process's input.
  void SetBatchNormGroup(const DataParallelGroup* group) { group_ = group; }

 private:
  struct Folded {
    torch::Tensor weight, bias;
    int64_t stride = 1, padding = 0;
  };
  std::vector<Folded> folded_;  // conv1, conv2[, downsample]; empty when not fused
  const DataParallelGroup* group_ = nullptr;
  torch::nn::Conv2d conv1_{nullptr}, conv2_{nullptr};
  torch::nn::BatchNorm2d bn1_{nullptr}, bn2_{nullptr};
  torch::nn::Sequential downsample_{nullptr};  // 1x1 conv + BN when the shape changes
};
TORCH_MODULE(BasicBlock);

class ResNetEncoderImpl : public torch::nn::Module {
 public:
  /// width_multiplier scales every stage's channels (at least 4 channels each).
  ResNetEncoderImpl(double width_multiplier, int latent_dim);
  /// x: (B, 1, H, W) normalized image -> (B, latent_dim).
  torch::Tensor forward(const torch::Tensor& x);
  /// BasicBlockImpl::FuseBatchNorm for the stem and every block (inference only).
  void FuseBatchNorm();
  /// The network with every BatchNorm folded (running statistics), for
  /// FusedEncoder; input_width x input_height [px] is the frame it will take.
  FoldedResNet FoldedLayers(int input_width, int input_height) const;
  /// BasicBlockImpl::SetBatchNormGroup for the stem and every block.
  void SetBatchNormGroup(const DataParallelGroup* group);

 private:
  torch::Tensor stem_w_, stem_b_;  // folded stem, when fused
  const DataParallelGroup* group_ = nullptr;
  torch::nn::Conv2d stem_{nullptr};
  torch::nn::BatchNorm2d stem_bn_{nullptr};
  torch::nn::Sequential stages_{nullptr};
  torch::nn::Linear head_{nullptr};
};
TORCH_MODULE(ResNetEncoder);

class PositionEncoderImpl : public torch::nn::Module {
 public:
  PositionEncoderImpl(int hidden, int layers, int latent_dim);
  /// r: (B, 3) normalized position -> (B, latent_dim).
  torch::Tensor forward(const torch::Tensor& r);

 private:
  torch::nn::Sequential net_{nullptr};
};
TORCH_MODULE(PositionEncoder);

/// The three terms of the paper's loss L_S over all ordered pairs (j, k) of a
/// batch, with D(a, b) = |a - b| (Euclidean, sqrt(|a - b|^2 + 1e-10)):
///   phi   = mean_jk (D(r_j, r_k) - D(phi_j, phi_k))^2,
///   psi   = mean_jk (D(psi_j, phi_k) - D(phi_j, phi_k))^2,
///   cross = mean_jk (D(psi_j, psi_k) - D(phi_j, phi_k))^2,
/// psi_I, phi_r: (B, d); r_m: (B, 3) positions [m] (the metric the latent copies).
struct MetricLossTerms {
  torch::Tensor phi, psi, cross;
  torch::Tensor total() const { return phi + psi + cross; }
};
MetricLossTerms MetricLoss(const torch::Tensor& psi_I, const torch::Tensor& phi_r,
                           const torch::Tensor& r_m);

/// Pairwise Euclidean distances (B, B) between the rows of a (B, d) and b (B, d).
torch::Tensor PairwiseDistance(const torch::Tensor& a, const torch::Tensor& b);

}  // namespace cwp
