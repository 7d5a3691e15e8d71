#include "cwp/core/sha256.h"

#include <openssl/evp.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <memory>

#include "cwp/core/error.h"

namespace cwp {
namespace {

struct MdCtxFree {
  void operator()(EVP_MD_CTX* c) const { EVP_MD_CTX_free(c); }
};
using MdCtx = std::unique_ptr<EVP_MD_CTX, MdCtxFree>;

MdCtx NewSha256() {
  MdCtx ctx(EVP_MD_CTX_new());
  CWP_CHECK(ctx != nullptr);
  CWP_CHECK(EVP_DigestInit_ex(ctx.get(), EVP_sha256(), nullptr) == 1);
  return ctx;
}

std::array<unsigned char, 32> FinishDigest(EVP_MD_CTX* ctx) {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  CWP_CHECK(EVP_DigestFinal_ex(ctx, digest, &len) == 1 && len == 32);
  std::array<unsigned char, 32> out;
  std::memcpy(out.data(), digest, 32);
  return out;
}

std::string Finish(EVP_MD_CTX* ctx) {
  const std::array<unsigned char, 32> digest = FinishDigest(ctx);
  static const char* kHex = "0123456789abcdef";
  std::string hex(64, '0');
  for (size_t i = 0; i < digest.size(); ++i) {
    hex[2 * i] = kHex[digest[i] >> 4];
    hex[2 * i + 1] = kHex[digest[i] & 15];
  }
  return hex;
}

}  // namespace

std::array<unsigned char, 32> Sha256Digest(std::string_view data) {
  MdCtx ctx = NewSha256();
  CWP_CHECK(EVP_DigestUpdate(ctx.get(), data.data(), data.size()) == 1);
  return FinishDigest(ctx.get());
}

std::string Sha256Hex(std::string_view data) {
  MdCtx ctx = NewSha256();
  CWP_CHECK(EVP_DigestUpdate(ctx.get(), data.data(), data.size()) == 1);
  return Finish(ctx.get());
}

std::string Sha256File(const std::filesystem::path& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  CWP_THROW_IF(f == nullptr, path.string(), ": cannot read: ", std::strerror(errno));
  MdCtx ctx = NewSha256();
  char buf[1 << 16];
  size_t n = 0;
  while ((n = std::fread(buf, 1, sizeof(buf), f)) > 0)
    CWP_CHECK(EVP_DigestUpdate(ctx.get(), buf, n) == 1);
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  CWP_THROW_IF(failed, path.string(), ": read failed");
  return Finish(ctx.get());
}

bool IsSha256Hex(std::string_view s) {
  if (s.size() != 64) return false;
  for (char c : s)
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  return true;
}

}  // namespace cwp
