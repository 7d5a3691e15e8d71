#pragma once
// The image encoder psi for inference on one frame at a time, as one chain of
// oneDNN primitives built once: each BatchNorm folded into its convolution, each
// ReLU and each residual sum fused into the convolution before it (post-ops),
// activations kept in oneDNN's blocked layout (nChw8c) from the stem to the
// pooling, every buffer allocated at construction. libtorch runs the same network
// op by op, allocating each activation; on a 64x48 frame that dispatch is most of
// the cost (see README "Speed", the control step). Torch-free and oneDNN-free
// header.
#include <Eigen/Core>
#include <memory>
#include <optional>
#include <vector>

#include "cwp/core/image.h"

namespace cwp {

/// One convolution with its BatchNorm folded in: y = W * x + b, W (out x in x k x k)
/// row-major (OIHW), square kernel, the same stride and zero padding on both axes.
struct FoldedConv {
  int in_channels = 0, out_channels = 0, kernel = 0, stride = 1, padding = 0;
  std::vector<float> weight;  ///< out * in * kernel * kernel
  std::vector<float> bias;    ///< out
};

/// psi after folding (see ResNetEncoder in encoder_nets.h): stem conv + ReLU,
/// max-pool 3x3/2 padding 1, basic blocks relu(conv2(relu(conv1(x))) + shortcut(x))
/// with shortcut the 1x1 downsample or the identity, global average pooling and the
/// linear head. Input: (x / 255 - 0.5) / 0.25 of the frame at input_width x
/// input_height.
struct FoldedResNet {
  struct Block {
    FoldedConv conv1, conv2;
    std::optional<FoldedConv> downsample;
  };
  int input_width = 0, input_height = 0;  ///< [px]
  FoldedConv stem;
  std::vector<Block> blocks;
  Eigen::MatrixXf head_weight;  ///< (latent x channels of the last block)
  Eigen::VectorXf head_bias;    ///< (latent)
};

/// psi(I) by the fused chain. Thread-safe: calls are serialized (the buffers are
/// preallocated); give each thread its own FusedEncoder for parallel frames.
class FusedEncoder {
 public:
  /// Builds the primitives and reorders the weights into oneDNN's layouts.
  /// Throws cwp::Error when the shapes do not chain.
  explicit FusedEncoder(const FoldedResNet& net);
  ~FusedEncoder();
  FusedEncoder(FusedEncoder&&) noexcept;
  FusedEncoder& operator=(FusedEncoder&&) noexcept;

  /// s(I): (latent). The frame is area-resized to the input size if it differs
  /// (as ImageEncoder::Encode does).
  Eigen::VectorXd Encode(const GrayImage& image) const;
  int latent_dim() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace cwp
