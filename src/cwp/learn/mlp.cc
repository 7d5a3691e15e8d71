#include "cwp/learn/mlp.h"

#include <torch/nn/init.h>
#include <torch/utils.h>

#include <mutex>

#include "cwp/core/error.h"

namespace cwp {

MlpImpl::MlpImpl(int in_features, int hidden, int out_features, int layers)
    : in_(in_features), hidden_(hidden), out_(out_features), layers_(layers) {
  CWP_THROW_IF(in_features < 1 || out_features < 1 || hidden < 1 || layers < 2,
               "perceptron needs in, out, hidden >= 1 and layers >= 2, got in=", in_features,
               " hidden=", hidden, " out=", out_features, " layers=", layers);
  reset();
}

void MlpImpl::reset() {
  net_ = torch::nn::Sequential();
  int width = in_;
  for (int l = 0; l < layers_ - 1; ++l) {
    net_->push_back(torch::nn::Linear(width, hidden_));
    net_->push_back(torch::nn::ReLU());
    width = hidden_;
  }
  net_->push_back(torch::nn::Linear(width, out_));
  net_ = register_module("net", net_);
  to(torch::kFloat64);
}

torch::Tensor MlpImpl::forward(const torch::Tensor& x) { return net_->forward(x); }

void MlpImpl::ZeroOutput() {
  torch::NoGradGuard no_grad;
  auto params = net_->parameters();
  params[params.size() - 2].zero_();
  params.back().zero_();
}

std::unique_lock<std::mutex> LockGlobalGenerator() {
  static std::mutex mutex;
  return std::unique_lock<std::mutex>(mutex);
}

Mlp MakeMlp(int in_features, int hidden, int out_features, int layers, std::uint64_t seed) {
  const auto lock = LockGlobalGenerator();
  torch::manual_seed(seed);
  return Mlp(in_features, hidden, out_features, layers);
}

Mlp CloneMlp(const Mlp& net) {
  const auto lock = LockGlobalGenerator();
  return Mlp(std::dynamic_pointer_cast<MlpImpl>(net->clone()));
}

torch::Tensor ToTensor(const double* data, int64_t rows, int64_t cols) {
  return torch::from_blob(const_cast<double*>(data), {rows, cols}, torch::kFloat64).clone();
}

}  // namespace cwp
