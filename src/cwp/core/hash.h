#pragma once
// Small deterministic hashes shared by every layer: SplitMix64 for deriving
// independent seeds (every random stream of the project comes from a user seed
// through these), FNV-1a for cache keys (cwp run's stage keys). Neither is an
// integrity check: files are checked by SHA-256 (sha256.h).
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <string>

namespace cwp {

/// One SplitMix64 step: x + golden ratio, then the avalanche finalizer.
inline std::uint64_t SplitMix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

/// The seed of sub-stream `index` of `seed`: SplitMix64(seed + golden * index),
/// i.e. the (index + 1)-th output of a SplitMix64 generator started at `seed`.
inline std::uint64_t MixSeed(std::uint64_t seed, std::uint64_t index) {
  return SplitMix64(seed + 0x9E3779B97F4A7C15ull * index);
}

constexpr std::uint64_t kFnv1aOffset = 0xcbf29ce484222325ull;
/// FNV-1a 64 over `size` bytes, continuing from `h` (incremental use).
inline std::uint64_t Fnv1a64(const void* data, std::size_t size, std::uint64_t h = kFnv1aOffset) {
  const auto* p = static_cast<const unsigned char*>(data);
  for (std::size_t i = 0; i < size; ++i) {
    h ^= p[i];
    h *= 0x100000001b3ull;
  }
  return h;
}
/// 16 lower-case hex digits.
inline std::string Hex64(std::uint64_t h) {
  char hex[17];
  std::snprintf(hex, sizeof(hex), "%016llx", static_cast<unsigned long long>(h));
  return hex;
}

}  // namespace cwp
