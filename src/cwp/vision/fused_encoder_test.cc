#include "cwp/vision/fused_encoder.h"

#include <gtest/gtest.h>
#include <torch/types.h>

#include "cwp/core/error.h"
#include "cwp/core/image_resize.h"
#include "cwp/vision/encoder.h"
#include "cwp/vision/encoder_nets.h"

namespace cwp {
namespace {

GrayImage Pattern(int w, int h, int seed) {
  GrayImage g(w, h);
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u)
      g.at(u, v) = static_cast<std::uint8_t>((u * 7 + v * 13 + seed * 31 + (u * v) % 17) % 256);
  return g;
}

// libtorch's forward of `net` on the frame, normalized as ImageEncoder does.
Eigen::VectorXd TorchForward(ResNetEncoder& net, const GrayImage& g) {
  torch::NoGradGuard no_grad;
  torch::Tensor x = torch::empty({1, 1, g.height, g.width});
  for (size_t p = 0; p < g.pixels.size(); ++p)
    x.data_ptr<float>()[p] = (g.pixels[p] * (1.0f / 255.0f) - 0.5f) * 4.0f;
  const torch::Tensor y = net->forward(x).to(torch::kFloat64).contiguous();
  return Eigen::Map<const Eigen::VectorXd>(y.data_ptr<double>(), y.numel());
}

// The fused chain against libtorch on networks whose BatchNorms have non-trivial
// running statistics: widths whose channels are multiples of 8 (blocked layout)
// and not (19, 38, 77, 154: plain layout), frames of two sizes (odd pooled sizes).
TEST(FusedEncoder, EqualsLibtorchsForwardToFloatRounding) {
  struct Case {
    double width;
    int w, h;
  };
  for (const Case c : {Case{0.375, 64, 48}, Case{0.3, 80, 60}, Case{0.25, 32, 24}}) {
    SCOPED_TRACE(testing::Message() << "width " << c.width << ", " << c.w << "x" << c.h);
    torch::manual_seed(7);
    ResNetEncoder net(c.width, 32);
    net->train();
    for (int i = 0; i < 3; ++i) net->forward(torch::randn({8, 1, c.h, c.w}) * 2 + 0.5);
    net->eval();
    const FusedEncoder fused(net->FoldedLayers(c.w, c.h));
    EXPECT_EQ(fused.latent_dim(), 32);
    for (int seed = 0; seed < 3; ++seed) {
      const GrayImage g = Pattern(c.w, c.h, seed);
      const Eigen::VectorXd want = TorchForward(net, g);
      const Eigen::VectorXd got = fused.Encode(g);
      ASSERT_EQ(got.size(), 32);
      EXPECT_LT((got - want).cwiseAbs().maxCoeff(), 1e-4 * (1 + want.cwiseAbs().maxCoeff()));
      EXPECT_GT(want.norm(), 1e-3);  // not a trivially zero output
    }
  }
}

// Through ImageEncoder: MakeFused gives Encode's output, a 960x720 frame is
// area-resized first, and repeated calls give the same result (buffers reused).
TEST(FusedEncoder, MatchesImageEncoderOnATelloFrame) {
  const ImageEncoder encoder(EncoderOptions{}, 3);
  const FusedEncoder fused = encoder.MakeFused();
  const GrayImage frame = Pattern(960, 720, 1);
  const Eigen::VectorXd want = encoder.Encode(ResizeArea(frame, 64, 48));
  const Eigen::VectorXd got = fused.Encode(frame);
  EXPECT_LT((got - want).cwiseAbs().maxCoeff(), 1e-4 * (1 + want.cwiseAbs().maxCoeff()));
  EXPECT_EQ(fused.Encode(frame), got);
  EXPECT_NE(fused.Encode(Pattern(960, 720, 2)), got);
  EXPECT_THROW(fused.Encode(GrayImage()), Error);
}

TEST(FusedEncoder, RefusesShapesThatDoNotChain) {
  torch::manual_seed(1);
  ResNetEncoder net(0.25, 8);
  FoldedResNet folded = net->FoldedLayers(32, 24);
  FoldedResNet wrong = folded;
  wrong.blocks[1].conv1.in_channels = 5;
  EXPECT_THROW(FusedEncoder{wrong}, Error);
  wrong = folded;
  wrong.head_weight.resize(8, 3);
  EXPECT_THROW(FusedEncoder{wrong}, Error);
  wrong = folded;
  wrong.input_width = 4;
  EXPECT_THROW(FusedEncoder{wrong}, Error);
}

}  // namespace
}  // namespace cwp
