#pragma once
// An 8-bit grayscale image, row-major, the pixel type of every camera frame.
#include <cstddef>
#include <cstdint>
#include <vector>

namespace cwp {

struct GrayImage {
  int width = 0;                     ///< [px]
  int height = 0;                    ///< [px]
  std::vector<std::uint8_t> pixels;  ///< (height x width), row-major

  GrayImage() = default;
  GrayImage(int w, int h, std::uint8_t fill = 0)
      : width(w), height(h), pixels(static_cast<size_t>(w) * h, fill) {}
  std::uint8_t& at(int u, int v) { return pixels[static_cast<size_t>(v) * width + u]; }
  std::uint8_t at(int u, int v) const { return pixels[static_cast<size_t>(v) * width + u]; }
  bool empty() const { return pixels.empty(); }
};

}  // namespace cwp
