#pragma once
// Atomic output: a file is written to a temporary name beside its target and
// renamed into place, so a reader never sees a half-written file and a failed
// command leaves no output behind.
#include <filesystem>
#include <string>
#include <string_view>

namespace cwp {

/// Writes `contents` to `path` atomically. Creates the parent directory. Throws
/// cwp::Error naming the path on any I/O failure.
void WriteFileAtomic(const std::filesystem::path& path, std::string_view contents);
/// Reads a whole file. Throws cwp::Error naming the path when it cannot be read.
std::string ReadFile(const std::filesystem::path& path);
/// Creates `dir` (and parents). Throws cwp::Error if it exists as a non-directory.
void EnsureDirectory(const std::filesystem::path& dir);

}  // namespace cwp
