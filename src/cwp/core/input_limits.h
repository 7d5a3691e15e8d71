#pragma once
// Caps on the sizes that input files claim, checked before anything is allocated
// from them, and overflow-checked size arithmetic. docs/inputs.md lists every cap
// and why it has its value.
#include <cstdint>
#include <initializer_list>
#include <limits>
#include <string>
#include <vector>

#include "cwp/core/error.h"

namespace cwp {

/// A JSON file (config, metadata, report) larger than this is refused unread.
inline constexpr std::uintmax_t kMaxJsonFileBytes = std::uintmax_t{64} << 20;  // 64 MiB
/// A trajectory CSV larger than this is refused unread.
inline constexpr std::uintmax_t kMaxCsvFileBytes = std::uintmax_t{1} << 30;  // 1 GiB
/// Columns of a trajectory CSV (traj, t, x, dx and u together).
inline constexpr int kMaxCsvColumns = 4096;
/// Objects and arrays nested deeper than this in a JSON file are refused.
inline constexpr int kMaxJsonDepth = 64;
/// Side of an image in a flight dataset [px] (the Tello streams 960 x 720).
inline constexpr std::int64_t kMaxImageSide = 8192;
/// Frames of one flight dataset (a day of flight at 30 Hz is 2.6 million).
inline constexpr std::int64_t kMaxFrames = 100'000'000;
/// Trajectories of one flight dataset.
inline constexpr std::int64_t kMaxTrajectories = 10'000'000;
/// Extra per-frame columns of a flight dataset.
inline constexpr std::int64_t kMaxExtraColumns = 1024;
/// Deflate cannot compress by more than about 1032:1; a dataset claiming more raw
/// bytes than this many times its stored bytes is lying about its shape.
inline constexpr std::uint64_t kMaxCompressionRatio = 1100;
/// Largest chunk of an HDF5 dataset, in bytes (cwp writes <= ~2 MiB): libhdf5
/// allocates a whole chunk to read any part of it, whatever the dataset's size.
inline constexpr std::uint64_t kMaxHdf5ChunkBytes = std::uint64_t{64} << 20;
/// Largest element of a numeric HDF5 dataset in the file, in bytes.
inline constexpr std::size_t kMaxHdf5ElementBytes = 16;
/// Width (units per layer, state and action dimensions) of a network read from a
/// file or config: 4096^2 float weights are 64 MB a layer.
inline constexpr int kMaxNetworkWidth = 4096;
/// Layers of such a network.
inline constexpr int kMaxNetworkLayers = 64;
/// Points of a scenario start grid (the paper's grids have 99 and 306).
inline constexpr std::int64_t kMaxGridPoints = 1'000'000;

/// The product of `factors`; cwp::Error "WHAT: A x B x ... overflows" when it
/// exceeds `limit` or 2^63 - 1, or a factor is negative.
inline std::int64_t CheckedProduct(const std::vector<std::int64_t>& factors,
                                   const std::string& what,
                                   std::int64_t limit = std::numeric_limits<std::int64_t>::max()) {
  std::int64_t product = 1;
  bool overflow = false;
  for (std::int64_t f : factors) {
    CWP_THROW_IF(f < 0, what, ": negative size ", f);
    if (overflow || __builtin_mul_overflow(product, f, &product)) overflow = true;
  }
  if (overflow || product > limit) {
    std::string shape;
    for (std::int64_t f : factors) shape += (shape.empty() ? "" : " x ") + std::to_string(f);
    throw Error(what + ": " + shape +
                (overflow ? " overflows a 64-bit size"
                          : " = " + std::to_string(product) + " exceeds the limit of " +
                                std::to_string(limit)));
  }
  return product;
}
inline std::int64_t CheckedProduct(std::initializer_list<std::int64_t> factors,
                                   const std::string& what,
                                   std::int64_t limit = std::numeric_limits<std::int64_t>::max()) {
  return CheckedProduct(std::vector<std::int64_t>(factors), what, limit);
}

}  // namespace cwp
