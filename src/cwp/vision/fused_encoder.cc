#include "cwp/vision/fused_encoder.h"

#include <algorithm>
#include <cstring>
#include <mutex>
#include <oneapi/dnnl/dnnl.hpp>
#include <string>
#include <unordered_map>

#include "cwp/core/error.h"
#include "cwp/core/image_resize.h"

namespace cwp {
namespace {
using dnnl::memory;
using Tag = memory::format_tag;
using Dt = memory::data_type;

// Activations in nChw8c (8 channels interleaved: the AVX2 kernels' layout) when the
// channel count allows it, plain NCHW otherwise (oneDNN runs both).
memory::desc Activation(int c, int h, int w) {
  return memory::desc({1, c, h, w}, Dt::f32, c % 8 == 0 ? Tag::nChw8c : Tag::nchw);
}

int OutSize(int in, int kernel, int stride, int padding) {
  return (in + 2 * padding - kernel) / stride + 1;
}
}  // namespace

struct FusedEncoder::Impl {
  struct Step {
    dnnl::primitive primitive;
    std::unordered_map<int, memory> args;
  };
  dnnl::engine engine{dnnl::engine::kind::cpu, 0};
  dnnl::stream stream{engine};
  std::vector<Step> steps;
  memory input, pooled;
  int width = 0, height = 0, channels = 0;
  Eigen::MatrixXf head_weight;
  Eigen::VectorXf head_bias;
  mutable std::mutex mutex;

  // Tensor in activation layout: (memory, channels, height, width).
  struct Act {
    memory m;
    int c = 0, h = 0, w = 0;
  };

  // dst = [relu](conv(src) [+ dst]); a new dst unless `into` is given (the residual).
  Act Conv(const Act& src, const FoldedConv& f, bool relu, const Act* into) {
    CWP_THROW_IF(f.in_channels != src.c, "fused encoder: a convolution takes ", f.in_channels,
                 " channels, its input has ", src.c);
    CWP_THROW_IF(f.weight.size() != static_cast<size_t>(f.out_channels) * f.in_channels * f.kernel *
                                        f.kernel ||
                     f.bias.size() != static_cast<size_t>(f.out_channels),
                 "fused encoder: a convolution's weights do not match its shape");
    const int ho = OutSize(src.h, f.kernel, f.stride, f.padding);
    const int wo = OutSize(src.w, f.kernel, f.stride, f.padding);
    Act dst = into
                  ? *into
                  : Act{memory(Activation(f.out_channels, ho, wo), engine), f.out_channels, ho, wo};
    CWP_THROW_IF(dst.c != f.out_channels || dst.h != ho || dst.w != wo,
                 "fused encoder: a residual sum does not match its convolution's output");
    const memory::dims wdims{f.out_channels, f.in_channels, f.kernel, f.kernel};
    const memory::desc bias_md({f.out_channels}, Dt::f32, Tag::x);
    dnnl::convolution_forward::desc d(
        dnnl::prop_kind::forward_inference, dnnl::algorithm::convolution_direct, src.m.get_desc(),
        memory::desc(wdims, Dt::f32, Tag::any), bias_md, dst.m.get_desc(), {f.stride, f.stride},
        {f.padding, f.padding}, {f.padding, f.padding});
    dnnl::post_ops ops;
    if (into) ops.append_sum(1.0f);
    if (relu) ops.append_eltwise(1.0f, dnnl::algorithm::eltwise_relu, 0.0f, 0.0f);
    dnnl::primitive_attr attr;
    attr.set_post_ops(ops);
    const dnnl::convolution_forward::primitive_desc pd(d, attr, engine);
    // The weights in the layout the chosen kernel reads, reordered once.
    std::vector<float> w_copy = f.weight;
    memory w_user(memory::desc(wdims, Dt::f32, Tag::oihw), engine, w_copy.data());
    memory w(pd.weights_desc(), engine);
    dnnl::reorder(w_user, w).execute(stream, w_user, w);
    memory b(bias_md, engine);
    std::memcpy(b.get_data_handle(), f.bias.data(), f.bias.size() * sizeof(float));
    stream.wait();
    steps.push_back({dnnl::convolution_forward(pd),
                     {{DNNL_ARG_SRC, src.m},
                      {DNNL_ARG_WEIGHTS, w},
                      {DNNL_ARG_BIAS, b},
                      {DNNL_ARG_DST, dst.m}}});
    return dst;
  }

  Act Pool(const Act& src, dnnl::algorithm algorithm, int kh, int kw, int stride, int padding,
           const memory::desc& dst_md) {
    const int ho = OutSize(src.h, kh, stride, padding), wo = OutSize(src.w, kw, stride, padding);
    Act dst{memory(dst_md, engine), src.c, ho, wo};
    dnnl::pooling_forward::desc d(dnnl::prop_kind::forward_inference, algorithm, src.m.get_desc(),
                                  dst_md, {stride, stride}, {kh, kw}, {padding, padding},
                                  {padding, padding});
    const dnnl::pooling_forward::primitive_desc pd(d, engine);
    steps.push_back({dnnl::pooling_forward(pd), {{DNNL_ARG_SRC, src.m}, {DNNL_ARG_DST, dst.m}}});
    return dst;
  }

  void Build(const FoldedResNet& net) {
    CWP_THROW_IF(net.input_width < 8 || net.input_height < 8,
                 "fused encoder: input must be at least 8x8 px, got ", net.input_width, "x",
                 net.input_height);
    CWP_THROW_IF(net.stem.in_channels != 1,
                 "fused encoder: the stem takes gray frames (1 channel)");
    width = net.input_width;
    height = net.input_height;
    input = memory(memory::desc({1, 1, height, width}, Dt::f32, Tag::nchw), engine);
    Act x = Conv(Act{input, 1, height, width}, net.stem, /*relu=*/true, nullptr);
    const int ph = OutSize(x.h, 3, 2, 1), pw = OutSize(x.w, 3, 2, 1);
    x = Pool(x, dnnl::algorithm::pooling_max, 3, 3, 2, 1, Activation(x.c, ph, pw));
    for (const FoldedResNet::Block& b : net.blocks) {
      const Act y = Conv(x, b.conv1, /*relu=*/true, nullptr);
      // The shortcut is written first; conv2 then adds onto it (post-op sum) and
      // applies the ReLU. The identity shortcut is the block's input itself.
      const Act shortcut = b.downsample ? Conv(x, *b.downsample, /*relu=*/false, nullptr) : x;
      x = Conv(y, b.conv2, /*relu=*/true, &shortcut);
    }
    channels = x.c;
    // Global average pooling into plain (1, C, 1, 1): the head reads C floats.
    x = Pool(x, dnnl::algorithm::pooling_avg_exclude_padding, x.h, x.w, 1, 0,
             memory::desc({1, x.c, 1, 1}, Dt::f32, Tag::nchw));
    pooled = x.m;
    CWP_THROW_IF(
        net.head_weight.cols() != channels || net.head_bias.size() != net.head_weight.rows(),
        "fused encoder: the head takes ", net.head_weight.cols(), " features, the last ",
        "block gives ", channels);
    head_weight = net.head_weight;
    head_bias = net.head_bias;
  }
};

FusedEncoder::FusedEncoder(const FoldedResNet& net) : impl_(std::make_unique<Impl>()) {
  try {
    impl_->Build(net);
  } catch (const dnnl::error& e) {
    throw Error(std::string("fused encoder: oneDNN refused the network (") + e.what() + ")");
  }
}
FusedEncoder::~FusedEncoder() = default;
FusedEncoder::FusedEncoder(FusedEncoder&&) noexcept = default;
FusedEncoder& FusedEncoder::operator=(FusedEncoder&&) noexcept = default;

int FusedEncoder::latent_dim() const { return static_cast<int>(impl_->head_bias.size()); }

Eigen::VectorXd FusedEncoder::Encode(const GrayImage& image) const {
  CWP_THROW_IF(image.empty(), "fused encoder: empty image");
  Impl& m = *impl_;
  const GrayImage& g = (image.width == m.width && image.height == m.height)
                           ? image
                           : ResizeArea(image, m.width, m.height);
  std::lock_guard<std::mutex> lock(m.mutex);
  float* in = static_cast<float*>(m.input.get_data_handle());
  // The same float operations as NormalizeImages(ImagesToUnitTensor(...)).
  for (size_t p = 0; p < g.pixels.size(); ++p)
    in[p] = (g.pixels[p] * (1.0f / 255.0f) - 0.5f) * 4.0f;
  for (Impl::Step& s : m.steps) s.primitive.execute(m.stream, s.args);
  m.stream.wait();
  const Eigen::Map<const Eigen::VectorXf> features(
      static_cast<const float*>(m.pooled.get_data_handle()), m.channels);
  return (m.head_weight * features + m.head_bias).cast<double>();
}

}  // namespace cwp
