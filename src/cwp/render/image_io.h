#pragma once
// Reading and writing 8-bit gray images (ViSP-free header; C++17 and C++20).
#include <filesystem>

#include "cwp/core/image.h"

namespace cwp {

/// Reads an image file (PNG, PGM/PPM, JPEG: whatever ViSP's vpImageIo reads) as
/// 8-bit gray (colour converted to luminance). Throws cwp::Error naming the file
/// when it is missing, unreadable, or not an image.
GrayImage ReadGrayImage(const std::filesystem::path& path);

/// Encodes `image` as an 8-bit gray PNG (libpng) and writes it atomically
/// (temporary file beside `path`, then rename; the parent directory is created).
/// Throws cwp::Error naming the path on failure or for an empty image.
void WritePngAtomic(const std::filesystem::path& path, const GrayImage& image);

}  // namespace cwp
