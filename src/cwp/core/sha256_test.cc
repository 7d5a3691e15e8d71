#include "cwp/core/sha256.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include "cwp/core/error.h"

namespace cwp {
namespace {
namespace fs = std::filesystem;

// The known answers of FIPS 180-2, appendix B.1 and the empty message.
TEST(Sha256, FipsKnownAnswers) {
  EXPECT_EQ(Sha256Hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(Sha256Hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(Sha256Hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
}

// A file hashed in blocks gives the digest of its bytes (here larger than one
// 64 KiB read block); one flipped bit changes it.
TEST(Sha256, FileEqualsStringAndSeesOneBit) {
  const fs::path p = fs::temp_directory_path() / ("cwp_sha256_" + std::to_string(::getpid()));
  std::string bytes(200000, '\0');
  for (size_t i = 0; i < bytes.size(); ++i) bytes[i] = static_cast<char>(i * 7 + 3);
  { std::ofstream(p, std::ios::binary) << bytes; }
  EXPECT_EQ(Sha256File(p), Sha256Hex(bytes));
  EXPECT_TRUE(IsSha256Hex(Sha256File(p)));
  bytes[123456] ^= 1;
  EXPECT_NE(Sha256File(p), Sha256Hex(bytes));
  fs::remove(p);
  EXPECT_THROW(Sha256File(p), Error);
  EXPECT_FALSE(IsSha256Hex("abc"));
  EXPECT_FALSE(IsSha256Hex(std::string(64, 'G')));
}

}  // namespace
}  // namespace cwp
