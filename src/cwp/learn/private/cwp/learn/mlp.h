#pragma once
// Multilayer perceptrons (libtorch). Internal to the training layers: this header
// includes torch and must not appear in headers of layers that do not train.
#include <torch/nn/cloneable.h>
#include <torch/nn/module.h>
#include <torch/nn/modules/activation.h>
#include <torch/nn/modules/container/sequential.h>
#include <torch/nn/modules/linear.h>
#include <torch/types.h>

#include <cstdint>
#include <mutex>

namespace cwp {

/// A `layers`-layer perceptron in -> hidden -> ... -> hidden -> out with ReLU after
/// every hidden layer and a linear output (the paper's "4-layer perceptron with
/// ReLU activations after each hidden layer" for layers = 4). Double precision.
class MlpImpl : public torch::nn::Cloneable<MlpImpl> {
 public:
  MlpImpl(int in_features, int hidden, int out_features, int layers = 4);
  /// x: (batch x in_features) -> (batch x out_features).
  torch::Tensor forward(const torch::Tensor& x);
  /// (Re)creates the layers with fresh weights (required by Cloneable).
  void reset() override;
  /// Sets the output layer's weights and bias to zero (the network then outputs
  /// 0; the hidden layers keep their random weights, so training moves it).
  void ZeroOutput();
  int in_features() const { return in_; }
  int out_features() const { return out_; }

 private:
  int in_, hidden_, out_, layers_;
  torch::nn::Sequential net_{nullptr};
};
TORCH_MODULE(Mlp);

/// libtorch draws every new module's initial weights from its process-wide
/// generator, and Cloneable::clone() constructs fresh layers (drawing) before it
/// copies the weights. This lock is held by every construction and clone of the
/// training layers' networks (MakeMlp, CloneMlp, the encoder's networks, the
/// loaders' networks whose weights are then read from file), so that threads
/// building networks at once (the pipeline's training jobs) never draw inside
/// another's seeded sequence, which made a DDPG job's initial weights depend on
/// what another worker thread was loading at the time. (The encoder's training
/// also draws its augmentation noise from that generator, seeded per epoch, so
/// it runs alone in its process, as the pipeline's encoder stage does.)
std::unique_lock<std::mutex> LockGlobalGenerator();

/// Deterministic initialization: seeds libtorch's generator before construction.
Mlp MakeMlp(int in_features, int hidden, int out_features, int layers, std::uint64_t seed);
/// A deep copy of `net` (its weights; the copy's fresh layers are drawn under
/// LockGlobalGenerator).
Mlp CloneMlp(const Mlp& net);

/// Converts a row-major Eigen-like buffer (rows x cols doubles) to a tensor copy.
torch::Tensor ToTensor(const double* data, int64_t rows, int64_t cols);

}  // namespace cwp
