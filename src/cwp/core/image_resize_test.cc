#include "cwp/core/image_resize.h"

#include <gtest/gtest.h>

#include "cwp/core/error.h"

namespace cwp {
namespace {

TEST(ImageResizeTest, IntegerFactorIsTheBlockMean) {
  GrayImage in(6, 4);
  for (int v = 0; v < 4; ++v)
    for (int u = 0; u < 6; ++u) in.at(u, v) = static_cast<std::uint8_t>(10 * u + 60 * v);
  const GrayImage out = ResizeArea(in, 3, 2);
  ASSERT_EQ(out.width, 3);
  ASSERT_EQ(out.height, 2);
  // Block (0,0): pixels 0,10,60,70 -> 35; block (2,1): 160,170,220,230 -> 195.
  EXPECT_EQ(out.at(0, 0), 35);
  EXPECT_EQ(out.at(1, 0), 55);
  EXPECT_EQ(out.at(2, 1), 195);
}

TEST(ImageResizeTest, FractionalFactorWeighsCoverage) {
  // 3 -> 2 pixels: output 0 covers [0, 1.5): (1 * a + 0.5 * b) / 1.5.
  GrayImage in(3, 1);
  in.at(0, 0) = 0;
  in.at(1, 0) = 90;
  in.at(2, 0) = 180;
  const GrayImage out = ResizeArea(in, 2, 1);
  EXPECT_EQ(out.at(0, 0), 30);   // (0 + 45) / 1.5
  EXPECT_EQ(out.at(1, 0), 150);  // (45 + 180) / 1.5
}

TEST(ImageResizeTest, ConstantStaysConstantAndMeanIsKept) {
  const GrayImage flat(960, 720, 77);
  const GrayImage small = ResizeArea(flat, 64, 48);
  for (auto p : small.pixels) EXPECT_EQ(p, 77);
  GrayImage ramp(960, 720);
  double mean_in = 0, mean_out = 0;
  for (int v = 0; v < 720; ++v)
    for (int u = 0; u < 960; ++u)
      mean_in += (ramp.at(u, v) = static_cast<std::uint8_t>((u * 7 + v * 3) % 256));
  const GrayImage r = ResizeArea(ramp, 64, 48);
  for (auto p : r.pixels) mean_out += p;
  EXPECT_NEAR(mean_out / r.pixels.size(), mean_in / ramp.pixels.size(), 0.6);
}

TEST(ImageResizeTest, IntegerFactorFastPathIsTheRoundedBlockMean) {
  // 960x720 -> 64x48 (integer 15x15 blocks) is the rounded exact block mean.
  GrayImage in(960, 720);
  for (int v = 0; v < 720; ++v)
    for (int u = 0; u < 960; ++u)
      in.at(u, v) = static_cast<std::uint8_t>((u * 7 + v * 13 + (u * v) % 17) % 256);
  const GrayImage fast = ResizeArea(in, 64, 48);
  for (int v = 0; v < 48; ++v)
    for (int u = 0; u < 64; ++u) {
      double m = 0;
      for (int r = 0; r < 15; ++r)
        for (int c = 0; c < 15; ++c) m += in.at(u * 15 + c, v * 15 + r);
      EXPECT_NEAR(fast.at(u, v), m / 225.0, 0.5 + 1e-9);
    }
}

TEST(ImageResizeTest, RefusesBadInput) {
  EXPECT_THROW(ResizeArea(GrayImage(), 4, 4), Error);
  EXPECT_THROW(ResizeArea(GrayImage(4, 4), 0, 4), Error);
}

TEST(ImageResizeTest, IntegerUpscaleEqualsAreaResize) {
  GrayImage in(48, 36);
  for (int v = 0; v < 36; ++v)
    for (int u = 0; u < 48; ++u) in.at(u, v) = static_cast<std::uint8_t>((u * 31 + v * 17) % 256);
  for (int k : {1, 2, 3}) {
    const GrayImage a = UpscaleInteger(in, k), b = ResizeArea(in, 48 * k, 36 * k);
    ASSERT_EQ(a.width, b.width);
    EXPECT_EQ(a.pixels, b.pixels) << "factor " << k;
  }
  EXPECT_THROW(UpscaleInteger(in, 0), Error);
  EXPECT_THROW(UpscaleInteger(GrayImage(), 2), Error);
}

}  // namespace
}  // namespace cwp
