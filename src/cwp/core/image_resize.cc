#include "cwp/core/image_resize.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "cwp/core/error.h"

namespace cwp {
namespace {
struct Tap {
  int index;
  float weight;
};
// Weights of source pixels [0, n_in) for each of n_out output pixels: output
// pixel o covers source interval [o s, (o + 1) s), s = n_in / n_out.
std::vector<std::vector<Tap>> Taps(int n_in, int n_out) {
  std::vector<std::vector<Tap>> taps(n_out);
  const double s = static_cast<double>(n_in) / n_out;
  for (int o = 0; o < n_out; ++o) {
    const double a = o * s, b = (o + 1) * s;
    const double len = b - a;
    for (int i = static_cast<int>(std::floor(a));
         i < std::min(n_in, static_cast<int>(std::ceil(b))); ++i) {
      const double w = std::min<double>(b, i + 1) - std::max<double>(a, i);
      if (w > 1e-12) taps[o].push_back({i, static_cast<float>(w / len)});
    }
  }
  return taps;
}
}  // namespace

GrayImage ResizeArea(const GrayImage& in, int width, int height) {
  CWP_THROW_IF(in.empty(), "resize: empty input image");
  CWP_THROW_IF(width <= 0 || height <= 0, "resize: target size must be positive, got ", width, "x",
               height);
  if (width == in.width && height == in.height) return in;
  if (in.width % width == 0 && in.height % height == 0) {
    // Integer factors (960x720 -> 64x48 is 15x15): exact block means in integers.
    // The fy rows of a block are summed column by column first (a contiguous,
    // vectorized add over the whole row), then each run of fx columns.
    const int fx = in.width / width, fy = in.height / height;
    const unsigned n = static_cast<unsigned>(fx * fy);
    std::vector<unsigned> columns(static_cast<size_t>(in.width));
    GrayImage out(width, height);
    for (int v = 0; v < height; ++v) {
      std::fill(columns.begin(), columns.end(), 0u);
      for (int r = 0; r < fy; ++r) {
        const std::uint8_t* src = &in.pixels[static_cast<size_t>(v * fy + r) * in.width];
        for (int x = 0; x < in.width; ++x) columns[x] += src[x];
      }
      for (int u = 0; u < width; ++u) {
        unsigned sum = 0;
        for (int c = 0; c < fx; ++c) sum += columns[u * fx + c];
        out.at(u, v) = static_cast<std::uint8_t>((sum + n / 2) / n);
      }
    }
    return out;
  }
  const auto tu = Taps(in.width, width), tv = Taps(in.height, height);
  // Horizontal pass into floats, then vertical.
  std::vector<float> rows(static_cast<size_t>(in.height) * width);
  for (int v = 0; v < in.height; ++v) {
    const std::uint8_t* src = &in.pixels[static_cast<size_t>(v) * in.width];
    for (int u = 0; u < width; ++u) {
      float s = 0;
      for (const Tap& t : tu[u]) s += t.weight * src[t.index];
      rows[static_cast<size_t>(v) * width + u] = s;
    }
  }
  GrayImage out(width, height);
  for (int v = 0; v < height; ++v)
    for (int u = 0; u < width; ++u) {
      float s = 0;
      for (const Tap& t : tv[v]) s += t.weight * rows[static_cast<size_t>(t.index) * width + u];
      out.at(u, v) = static_cast<std::uint8_t>(std::clamp(std::lround(s), 0L, 255L));
    }
  return out;
}

GrayImage UpscaleInteger(const GrayImage& in, int factor) {
  CWP_THROW_IF(in.empty() || in.width < 1 || in.height < 1, "UpscaleInteger: empty input image");
  CWP_THROW_IF(factor < 1, "UpscaleInteger: factor must be >= 1, got ", factor);
  GrayImage out(in.width * factor, in.height * factor);
  for (int v = 0; v < in.height; ++v) {
    std::uint8_t* row = &out.pixels[static_cast<size_t>(v) * factor * out.width];
    const std::uint8_t* src = &in.pixels[static_cast<size_t>(v) * in.width];
    for (int u = 0; u < in.width; ++u)
      for (int k = 0; k < factor; ++k) row[u * factor + k] = src[u];
    for (int k = 1; k < factor; ++k)
      std::copy(row, row + out.width, row + static_cast<size_t>(k) * out.width);
  }
  return out;
}

}  // namespace cwp
