#pragma once
// A picture check a person can look at: a grid of frames written as one PNG.
// ViSP-free; C++17 and C++20.
#include <filesystem>
#include <vector>

#include "cwp/core/image.h"

namespace cwp {

struct ContactSheetOptions {
  int columns = 8;    ///< frames per row (fewer if there are fewer frames)
  int border_px = 1;  ///< border around and between cells [px]
  std::uint8_t border_gray = 255;
};

/// The sheet image: cells of the largest frame size, frames left-to-right,
/// top-to-bottom, smaller frames top-left aligned on background 0. Size:
/// cols * W + (cols + 1) * border by rows * H + (rows + 1) * border.
/// Throws cwp::Error for no frames or an empty frame.
GrayImage MakeContactSheet(const std::vector<GrayImage>& frames, const ContactSheetOptions& o = {});

/// MakeContactSheet, then WritePngAtomic (temporary file + rename, libpng).
void WriteContactSheet(const std::filesystem::path& path, const std::vector<GrayImage>& frames,
                       const ContactSheetOptions& o = {});

}  // namespace cwp
