#pragma once
// SHA-256 (FIPS 180-4) content hashes for integrity: every model file's digest is
// written into its metadata and checked on load, and a pipeline stage's manifest
// lists the digest of each output. The hashing is OpenSSL's libcrypto (EVP); the
// FNV-1a and SplitMix64 of hash.h stay for seeds and cache keys, where speed and
// determinism matter and an adversary or a bit flip does not.
#include <array>
#include <cstddef>
#include <filesystem>
#include <string>
#include <string_view>

namespace cwp {

/// SHA-256 of `data`: the 32 bytes of the digest.
std::array<unsigned char, 32> Sha256Digest(std::string_view data);
/// SHA-256 of `data`, as 64 lower-case hex digits.
std::string Sha256Hex(std::string_view data);
/// SHA-256 of the file's bytes, read in blocks, as 64 lower-case hex digits.
/// Throws cwp::Error naming the path when it cannot be read.
std::string Sha256File(const std::filesystem::path& path);
/// Whether `s` is 64 lower-case hex digits.
bool IsSha256Hex(std::string_view s);

}  // namespace cwp
