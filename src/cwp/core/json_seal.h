#pragma once
// A JSON metadata file that carries the SHA-256 of its own content, so a flipped
// digit in (say) a policy's scales is refused on load like a flipped byte in its
// weights. The seal is the digest of the compact dump of the object without the
// "content_sha256" key (nlohmann::json orders keys and prints doubles so that
// they read back exactly, so parse-then-dump gives the same text). Header-only:
// included by the layers that use nlohmann::json.
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "cwp/core/error.h"
#include "cwp/core/sha256.h"

namespace cwp {

inline constexpr const char* kContentSha256Key = "content_sha256";

/// Adds (or replaces) j["content_sha256"]. `j` must be an object.
inline void SealJson(nlohmann::json& j) {
  j.erase(kContentSha256Key);
  j[kContentSha256Key] = Sha256Hex(j.dump());
}

/// Throws a one-line cwp::Error naming `file` when the seal is missing or does
/// not match the content.
inline void CheckJsonSeal(const nlohmann::json& j, const std::filesystem::path& file) {
  CWP_THROW_IF(
      !j.is_object() || !j.contains(kContentSha256Key) || !j[kContentSha256Key].is_string(),
      file.string(), ": no content_sha256 (written by an older cwp, or not by cwp)");
  nlohmann::json body = j;
  body.erase(kContentSha256Key);
  CWP_THROW_IF(Sha256Hex(body.dump()) != j[kContentSha256Key].get<std::string>(), file.string(),
               ": SHA-256 of the content does not match its content_sha256 (file modified or "
               "truncated)");
}

/// Throws a one-line cwp::Error when `file` is missing or its SHA-256 differs
/// from `expected` (as recorded in `manifest`).
inline void CheckFileSha256(const std::filesystem::path& file, const std::string& expected,
                            const std::filesystem::path& manifest) {
  CWP_THROW_IF(!std::filesystem::exists(file), file.string(), ": no such file (listed in ",
               manifest.filename().string(), ")");
  CWP_THROW_IF(Sha256File(file) != expected, file.filename().string(), ": SHA-256 does not match ",
               manifest.filename().string(), " (file modified or truncated): ", file.string());
}

}  // namespace cwp
