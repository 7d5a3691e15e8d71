#include "cwp/plot/figure.h"

#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "cwp/core/error.h"
#include "cwp/core/test_temp.h"
#include "cwp/render/image_io.h"

namespace cwp {
namespace {
namespace fs = std::filesystem;

TEST(FigureTest, NiceTicks) {
  EXPECT_EQ(NiceTicks(0, 1, 5), (std::vector<double>{0, 0.2, 0.4, 0.6, 0.8, 1.0}));
  EXPECT_EQ(NiceTicks(-3, 7, 5), (std::vector<double>{-2, 0, 2, 4, 6}));
  EXPECT_TRUE(NiceTicks(1, 1).empty());
}

TEST(FigureTest, LogTicksAreDecadesOrRoundMantissas) {
  auto near = [](const std::vector<double>& got, const std::vector<double>& want) {
    if (got.size() != want.size()) return false;
    for (size_t i = 0; i < got.size(); ++i)
      if (std::abs(got[i] - want[i]) > 1e-12 * want[i]) return false;
    return true;
  };
  // 10^-3.2 .. 10^0.4: the whole decades inside.
  EXPECT_TRUE(near(LogTicks(-3.2, 0.4), {1e-3, 1e-2, 1e-1, 1}));
  // Thirteen decades: every third one.
  EXPECT_TRUE(near(LogTicks(-6, 6), {1e-6, 1e-3, 1, 1e3, 1e6}));
  // Less than a decade (0.003 .. 0.03): 1, 2, 5 times the decades, not 10^-2.5.
  EXPECT_TRUE(near(LogTicks(std::log10(0.003), std::log10(0.03)), {0.005, 0.01, 0.02}));
  // 0.3 .. 0.45: 1..9 times the decade.
  EXPECT_TRUE(near(LogTicks(std::log10(0.3), std::log10(0.45)), {0.3, 0.4}));
  EXPECT_TRUE(LogTicks(1, 1).empty());
}

TEST(FigureTest, WritesAPngWithTheDataDrawn) {
  PlotPanel p;
  p.title = "test";
  p.xlabel = "t [s]";
  p.ylabel = "|r - r*| [m]";
  PlotLine l;
  for (int i = 0; i <= 100; ++i) {
    l.x.push_back(i * 0.1);
    l.y.push_back(std::exp(-0.3 * i * 0.1));
  }
  l.color = {1, 0, 0};
  l.width_px = 4;
  l.label = "decay";
  p.lines.push_back(l);
  p.circles.push_back({5, 0.5, 1, {0, 0, 1}, 1.2, true, "circle"});
  const fs::path path = cwp::testing_util::TestTempPath("figure_test.png");
  fs::remove(path);
  WriteFigurePng(path, {p, p}, {.title = "two panels", .columns = 2});
  ASSERT_TRUE(fs::exists(path));
  const GrayImage g = ReadGrayImage(path.string());
  EXPECT_EQ(g.width, 1280);
  EXPECT_EQ(g.height, 440 + 34);
  // Red (gray ~76) pixels exist: the line was drawn; most of the image is white.
  long dark = 0, white = 0;
  for (auto v : g.pixels) {
    dark += v > 60 && v < 90;
    white += v > 250;
  }
  EXPECT_GT(dark, 500);
  EXPECT_GT(white, g.pixels.size() / 2);
}

TEST(FigureTest, RefusesBadInput) {
  PlotPanel p;
  PlotLine l;
  l.x = {1, 2};
  l.y = {1};
  p.lines.push_back(l);
  const fs::path path = cwp::testing_util::TestTempPath("figure_bad.png");
  fs::remove(path);
  EXPECT_THROW(WriteFigurePng(path, {p}), Error);
  EXPECT_THROW(WriteFigurePng(path, {}), Error);
  EXPECT_FALSE(fs::exists(path));
}

}  // namespace
}  // namespace cwp
