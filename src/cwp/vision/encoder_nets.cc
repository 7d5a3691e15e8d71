#include "cwp/vision/encoder_nets.h"

#include <torch/nn/functional/activation.h>
#include <torch/nn/functional/pooling.h>
#include <torch/nn/modules/activation.h>

#include <algorithm>
#include <cmath>
#include <tuple>
#include <variant>

#include "cwp/core/error.h"
#include "cwp/learn/data_parallel.h"

namespace cwp {
namespace F = torch::nn::functional;

namespace {
torch::nn::Conv2d Conv(int in, int out, int k, int stride, int pad) {
  return torch::nn::Conv2d(
      torch::nn::Conv2dOptions(in, out, k).stride(stride).padding(pad).bias(false));
}
}  // namespace

BasicBlockImpl::BasicBlockImpl(int in_channels, int out_channels, int stride) {
  conv1_ = register_module("conv1", Conv(in_channels, out_channels, 3, stride, 1));
  bn1_ = register_module("bn1", torch::nn::BatchNorm2d(out_channels));
  conv2_ = register_module("conv2", Conv(out_channels, out_channels, 3, 1, 1));
  bn2_ = register_module("bn2", torch::nn::BatchNorm2d(out_channels));
  if (stride != 1 || in_channels != out_channels) {
    downsample_ = register_module(
        "downsample", torch::nn::Sequential(Conv(in_channels, out_channels, 1, stride, 0),
                                            torch::nn::BatchNorm2d(out_channels)));
  }
}

namespace {
// (w, b) of conv followed by BatchNorm in eval mode: w' = w s, b' = beta - mu s,
// s = gamma / sqrt(var + eps) per output channel.
std::pair<torch::Tensor, torch::Tensor> Fold(const torch::nn::Conv2d& conv,
                                             const torch::nn::BatchNorm2d& bn) {
  torch::NoGradGuard no_grad;
  const torch::Tensor s = bn->weight / torch::sqrt(bn->running_var + bn->options.eps());
  return {(conv->weight * s.view({-1, 1, 1, 1})).contiguous(),
          (bn->bias - bn->running_mean * s).contiguous()};
}
}  // namespace

void BasicBlockImpl::FuseBatchNorm() {
  folded_.clear();
  auto add = [&](const torch::nn::Conv2d& c, const torch::nn::BatchNorm2d& b) {
    auto [w, bias] = Fold(c, b);
    folded_.push_back({w, bias, c->options.stride()->at(0), c->options.kernel_size()->at(0) / 2});
  };
  add(conv1_, bn1_);
  add(conv2_, bn2_);
  if (downsample_)
    add(torch::nn::Conv2d(std::dynamic_pointer_cast<torch::nn::Conv2dImpl>(downsample_->ptr(0))),
        torch::nn::BatchNorm2d(
            std::dynamic_pointer_cast<torch::nn::BatchNorm2dImpl>(downsample_->ptr(1))));
}

namespace {
FoldedConv ToFoldedConv(const torch::nn::Conv2d& conv, const torch::nn::BatchNorm2d& bn) {
  auto [w, b] = Fold(conv, bn);
  w = w.to(torch::kFloat32).contiguous();
  b = b.to(torch::kFloat32).contiguous();
  FoldedConv f;
  f.out_channels = static_cast<int>(w.size(0));
  f.in_channels = static_cast<int>(w.size(1));
  f.kernel = static_cast<int>(w.size(2));
  f.stride = static_cast<int>(conv->options.stride()->at(0));
  f.padding = f.kernel / 2;
  f.weight.assign(w.data_ptr<float>(), w.data_ptr<float>() + w.numel());
  f.bias.assign(b.data_ptr<float>(), b.data_ptr<float>() + b.numel());
  return f;
}
}  // namespace

FoldedResNet::Block BasicBlockImpl::FoldedLayers() const {
  FoldedResNet::Block b{ToFoldedConv(conv1_, bn1_), ToFoldedConv(conv2_, bn2_), std::nullopt};
  if (downsample_)
    b.downsample = ToFoldedConv(
        torch::nn::Conv2d(std::dynamic_pointer_cast<torch::nn::Conv2dImpl>(downsample_->ptr(0))),
        torch::nn::BatchNorm2d(
            std::dynamic_pointer_cast<torch::nn::BatchNorm2dImpl>(downsample_->ptr(1))));
  return b;
}

torch::Tensor BasicBlockImpl::forward(const torch::Tensor& x) {
  if (!folded_.empty()) {
    auto conv = [](const torch::Tensor& in, const Folded& f) {
      return torch::conv2d(in, f.weight, f.bias, f.stride, f.padding);
    };
    torch::Tensor y = torch::relu(conv(x, folded_[0]));
    y = conv(y, folded_[1]);
    return torch::relu(y + (folded_.size() > 2 ? conv(x, folded_[2]) : x));
  }
  auto bn = [&](torch::nn::BatchNorm2dImpl& b, const torch::Tensor& in) {
    return group_ && is_training() ? SyncBatchNorm(in, b, *group_) : b.forward(in);
  };
  torch::Tensor y = torch::relu(bn(*bn1_, conv1_->forward(x)));
  y = bn(*bn2_, conv2_->forward(y));
  torch::Tensor shortcut = x;
  if (downsample_)
    shortcut =
        bn(*std::dynamic_pointer_cast<torch::nn::BatchNorm2dImpl>(downsample_->ptr(1)),
           std::dynamic_pointer_cast<torch::nn::Conv2dImpl>(downsample_->ptr(0))->forward(x));
  return torch::relu(y + shortcut);
}

ResNetEncoderImpl::ResNetEncoderImpl(double width_multiplier, int latent_dim) {
  CWP_THROW_IF(!(width_multiplier > 0 && width_multiplier <= 4),
               "encoder: width multiplier must be in (0, 4], got ", width_multiplier);
  CWP_THROW_IF(latent_dim < 1, "encoder: latent dimension must be >= 1, got ", latent_dim);
  auto channels = [&](int base) {
    return std::max(4, static_cast<int>(std::lround(base * width_multiplier)));
  };
  const int c0 = channels(64);
  stem_ = register_module("stem", Conv(1, c0, 7, 2, 3));
  stem_bn_ = register_module("stem_bn", torch::nn::BatchNorm2d(c0));
  stages_ = torch::nn::Sequential();
  int in = c0;
  const int bases[4] = {64, 128, 256, 512};
  for (int s = 0; s < 4; ++s) {
    const int out = channels(bases[s]);
    stages_->push_back(BasicBlock(in, out, s == 0 ? 1 : 2));
    stages_->push_back(BasicBlock(out, out, 1));
    in = out;
  }
  stages_ = register_module("stages", stages_);
  head_ = register_module("head", torch::nn::Linear(in, latent_dim));
}

void ResNetEncoderImpl::FuseBatchNorm() {
  std::tie(stem_w_, stem_b_) = Fold(stem_, stem_bn_);
  for (size_t i = 0; i < stages_->size(); ++i) stages_->ptr<BasicBlockImpl>(i)->FuseBatchNorm();
}

FoldedResNet ResNetEncoderImpl::FoldedLayers(int input_width, int input_height) const {
  torch::NoGradGuard no_grad;
  FoldedResNet net;
  net.input_width = input_width;
  net.input_height = input_height;
  net.stem = ToFoldedConv(stem_, stem_bn_);
  for (size_t i = 0; i < stages_->size(); ++i)
    net.blocks.push_back(stages_->ptr<BasicBlockImpl>(i)->FoldedLayers());
  const torch::Tensor w = head_->weight.to(torch::kFloat32).contiguous();
  const torch::Tensor b = head_->bias.to(torch::kFloat32).contiguous();
  net.head_weight =
      Eigen::Map<const Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
          w.data_ptr<float>(), w.size(0), w.size(1));
  net.head_bias = Eigen::Map<const Eigen::VectorXf>(b.data_ptr<float>(), b.size(0));
  return net;
}

void ResNetEncoderImpl::SetBatchNormGroup(const DataParallelGroup* group) {
  group_ = group;
  for (size_t i = 0; i < stages_->size(); ++i)
    stages_->ptr<BasicBlockImpl>(i)->SetBatchNormGroup(group);
}

torch::Tensor ResNetEncoderImpl::forward(const torch::Tensor& x) {
  torch::Tensor y;
  if (stem_w_.defined())
    y = torch::relu(torch::conv2d(x, stem_w_, stem_b_, 2, 3));
  else if (group_ && is_training())
    y = torch::relu(SyncBatchNorm(stem_->forward(x), *stem_bn_, *group_));
  else
    y = torch::relu(stem_bn_->forward(stem_->forward(x)));
  y = F::max_pool2d(y, F::MaxPool2dFuncOptions(3).stride(2).padding(1));
  y = stages_->forward(y);
  y = y.mean({2, 3});  // global average pooling
  return head_->forward(y);
}

PositionEncoderImpl::PositionEncoderImpl(int hidden, int layers, int latent_dim) {
  CWP_THROW_IF(hidden < 1 || layers < 2 || latent_dim < 1,
               "position encoder needs hidden >= 1, layers >= 2, latent >= 1, got hidden=", hidden,
               " layers=", layers, " latent=", latent_dim);
  net_ = torch::nn::Sequential();
  int width = 3;
  for (int l = 0; l < layers - 1; ++l) {
    net_->push_back(torch::nn::Linear(width, hidden));
    net_->push_back(torch::nn::ReLU());
    width = hidden;
  }
  net_->push_back(torch::nn::Linear(width, latent_dim));
  net_ = register_module("net", net_);
}

torch::Tensor PositionEncoderImpl::forward(const torch::Tensor& r) { return net_->forward(r); }

torch::Tensor PairwiseDistance(const torch::Tensor& a, const torch::Tensor& b) {
  const torch::Tensor diff = a.unsqueeze(1) - b.unsqueeze(0);  // (B, B, d)
  return torch::sqrt(diff.pow(2).sum(-1) + 1e-10);
}

MetricLossTerms MetricLoss(const torch::Tensor& psi_I, const torch::Tensor& phi_r,
                           const torch::Tensor& r_m) {
  const torch::Tensor d_phi = PairwiseDistance(phi_r, phi_r);
  MetricLossTerms t;
  t.phi = (PairwiseDistance(r_m, r_m) - d_phi).pow(2).mean();
  t.psi = (PairwiseDistance(psi_I, phi_r) - d_phi).pow(2).mean();
  t.cross = (PairwiseDistance(psi_I, psi_I) - d_phi).pow(2).mean();
  return t;
}

}  // namespace cwp
