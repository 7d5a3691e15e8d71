#include "cwp/tello/h264.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "cwp/core/error.h"

namespace cwp {
namespace {

// A textured frame that moves with k (smooth blobs plus a gradient: what a
// camera in front of a painting sees, compressible but not trivial).
GrayImage Frame(int w, int h, int k) {
  GrayImage im(w, h);
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      const double x = (u + 3.0 * k) / w, y = (v + 2.0 * k) / h;
      const double g =
          128 + 60 * std::sin(9 * x + 2 * std::cos(7 * y)) + 40 * std::cos(13 * y - 3 * x);
      im.at(u, v) = static_cast<std::uint8_t>(std::clamp(g, 0.0, 255.0));
    }
  return im;
}

double MeanAbsDiff(const GrayImage& a, const GrayImage& b) {
  double s = 0;
  for (size_t i = 0; i < a.pixels.size(); ++i) s += std::abs(int(a.pixels[i]) - int(b.pixels[i]));
  return s / a.pixels.size();
}

TEST(H264, EncodeDecodeRoundTripAt960x720) {
  H264EncoderOptions o;
  o.gop = 10;
  H264Encoder enc(o);
  H264Decoder dec;
  std::vector<GrayImage> out;
  std::vector<GrayImage> sent;
  for (int k = 0; k < 20; ++k) {
    sent.push_back(Frame(960, 720, k));
    const auto au = enc.Encode(sent.back());
    ASSERT_FALSE(au.empty());
    for (const auto& d : PacketizeH264(au)) dec.FeedDatagram(d.data(), d.size(), &out);
    // The Tello framing decodes every frame as soon as its last datagram arrives.
    ASSERT_EQ(out.size(), sent.size()) << "frame " << k;
  }
  for (size_t k = 0; k < out.size(); ++k) {
    ASSERT_EQ(out[k].width, 960);
    ASSERT_EQ(out[k].height, 720);
    EXPECT_LT(MeanAbsDiff(out[k], sent[k]), 3.0) << "frame " << k;
  }
  EXPECT_EQ(dec.stats().errors, 0);
}

TEST(H264, ParserPathDecodesArbitrarilySplitBytes) {
  H264EncoderOptions o;
  o.width = 320, o.height = 240, o.gop = 5;
  H264Encoder enc(o);
  std::vector<std::uint8_t> stream;
  for (int k = 0; k < 12; ++k) {
    const auto au = enc.Encode(Frame(320, 240, k));
    stream.insert(stream.end(), au.begin(), au.end());
  }
  H264Decoder dec;
  std::vector<GrayImage> out;
  std::mt19937_64 rng(3);
  std::uniform_int_distribution<int> piece(1, 700);
  for (size_t i = 0; i < stream.size();) {
    const size_t n = std::min<size_t>(piece(rng), stream.size() - i);
    dec.Feed(stream.data() + i, n, &out);
    i += n;
  }
  dec.Flush(&out);
  EXPECT_EQ(out.size(), 12u);
  EXPECT_LT(MeanAbsDiff(out.back(), Frame(320, 240, 11)), 3.0);
}

TEST(H264, JoiningMidStreamWaitsForTheNextKeyframe) {
  H264EncoderOptions o;
  o.width = 320, o.height = 240, o.gop = 8;
  H264Encoder enc(o);
  H264Decoder dec;
  std::vector<GrayImage> out;
  for (int k = 0; k < 20; ++k) {
    const auto au = enc.Encode(Frame(320, 240, k));
    if (k < 3) continue;  // the viewer starts late: frames 3..7 reference a keyframe it never saw
    for (const auto& d : PacketizeH264(au)) dec.FeedDatagram(d.data(), d.size(), &out);
  }
  // Frames 8..19 follow the keyframe at 8; the P-frames before it are rejected.
  EXPECT_GE(out.size(), 12u);
  EXPECT_GT(dec.stats().errors, 0);
  EXPECT_LT(MeanAbsDiff(out.back(), Frame(320, 240, 19)), 3.0);
}

TEST(H264, LostDatagramsAndGarbageNeverCrashTheDecoder) {
  H264EncoderOptions o;
  o.width = 320, o.height = 240, o.gop = 10;
  H264Encoder enc(o);
  H264Decoder dec(400);
  std::vector<GrayImage> out;
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(0, 1);
  long fed = 0;
  for (int k = 0; k < 60; ++k) {
    for (const auto& d : PacketizeH264(enc.Encode(Frame(320, 240, k)), 400)) {
      if (u(rng) < 0.05) continue;  // 5% loss
      std::vector<std::uint8_t> b = d;
      if (u(rng) < 0.05) b[rng() % b.size()] ^= 0xff;  // corruption
      dec.FeedDatagram(b.data(), b.size(), &out);
      ++fed;
    }
    std::vector<std::uint8_t> junk(1 + rng() % 300);
    for (auto& x : junk) x = static_cast<std::uint8_t>(rng());
    if (k % 7 == 0) dec.FeedDatagram(junk.data(), junk.size(), &out);
  }
  EXPECT_GT(fed, 100);
  EXPECT_GT(out.size(), 20u);  // most frames still come out
  for (const auto& f : out) EXPECT_EQ(f.pixels.size(), 320u * 240u);
}

TEST(H264, PicturesOverMaxPixelsAreRefusedNotDecoded) {
  H264EncoderOptions o;
  o.width = 320, o.height = 240, o.gop = 5;
  H264Encoder enc(o);
  H264Decoder small(1460, 320 * 240 - 1), fits(1460, 320 * 240);
  std::vector<GrayImage> out_small, out_fits;
  for (int k = 0; k < 10; ++k)
    for (const auto& d : PacketizeH264(enc.Encode(Frame(320, 240, k)))) {
      small.FeedDatagram(d.data(), d.size(), &out_small);
      fits.FeedDatagram(d.data(), d.size(), &out_fits);
    }
  EXPECT_EQ(out_fits.size(), 10u);
  EXPECT_EQ(fits.stats().errors, 0);
  EXPECT_TRUE(out_small.empty());
  EXPECT_GE(small.stats().errors, 10);  // every picture refused
  EXPECT_THROW(H264Decoder(1460, 100), Error);
  EXPECT_THROW(H264Decoder(0), Error);
}

TEST(H264, PacketizationLikeTheDrone) {
  std::vector<std::uint8_t> au(1460 * 3 + 100, 7);
  auto d = PacketizeH264(au);
  ASSERT_EQ(d.size(), 4u);
  EXPECT_EQ(d[0].size(), 1460u);
  EXPECT_EQ(d[3].size(), 100u);
  au.resize(1460 * 2);
  d = PacketizeH264(au);
  ASSERT_EQ(d.size(), 3u) << "a unit filling its datagrams exactly gets a short terminator";
  EXPECT_EQ(d[2], std::vector<std::uint8_t>{0});
}

TEST(H264, RejectsBadSizes) {
  H264EncoderOptions o;
  o.width = 961;
  EXPECT_THROW(H264Encoder{o}, Error);
  H264Encoder enc(H264EncoderOptions{});
  EXPECT_THROW(enc.Encode(GrayImage(320, 240)), Error);
}

}  // namespace
}  // namespace cwp
