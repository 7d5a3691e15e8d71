#include "cwp/core/file_util.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>

#include "cwp/core/error.h"
#include "cwp/core/json_seal.h"
#include "cwp/core/sha256.h"

namespace cwp {
namespace {
namespace fs = std::filesystem;
using ::testing::HasSubstr;

fs::path FreshDir(const std::string& name) {
  const fs::path d =
      fs::temp_directory_path() / ("cwp_file_util_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

int CountTemps(const fs::path& dir) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(dir)) n += IsAtomicTemp(e.path()) ? 1 : 0;
  return n;
}

TEST(FileUtil, WriteFileAtomicReplacesAndLeavesNoTemporary) {
  const fs::path d = FreshDir("atomic");
  WriteFileAtomic(d / "a.txt", "one");
  WriteFileAtomic(d / "a.txt", "two");
  EXPECT_EQ(ReadFile(d / "a.txt"), "two");
  EXPECT_EQ(CountTemps(d), 0);
  // The file gets the usual permissions (0666 less the umask), not mkstemp's 0600.
  const mode_t mask = ::umask(022);
  ::umask(mask);
  struct stat st {};
  ASSERT_EQ(::stat((d / "a.txt").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0666 & ~mask);
  fs::remove_all(d);
}

TEST(FileUtil, UniqueTemporariesDiffer) {
  const fs::path d = FreshDir("unique");
  const fs::path a = CreateUniqueTemp(d / "x.pt"), b = CreateUniqueTemp(d / "x.pt");
  EXPECT_NE(a, b);
  EXPECT_TRUE(IsAtomicTemp(a));
  EXPECT_FALSE(IsAtomicTemp(d / "x.pt"));
  EXPECT_EQ(a.parent_path(), d);  // same directory: rename stays on one filesystem
  fs::remove_all(d);
}

// A set whose second member fails to stage leaves neither file behind (the
// margins.csv without its lyapunov.json of the issue).
TEST(FileUtil, FileSetFailingMidwayCommitsNothing) {
  const fs::path d = FreshDir("set");
  {
    FileSet set;
    set.Add(d / "margins.csv", "a,b\n");
    EXPECT_THROW(set.AddWith(d / "lyapunov.json",
                             [](const fs::path&) { throw Error("disk full (simulated)"); }),
                 Error);
  }
  EXPECT_FALSE(fs::exists(d / "margins.csv"));
  EXPECT_FALSE(fs::exists(d / "lyapunov.json"));
  EXPECT_EQ(CountTemps(d), 0);
  FileSet set;
  const std::string h = set.Add(d / "model.pt", "weights");
  set.Add(d / "model.json", "{}");
  EXPECT_FALSE(fs::exists(d / "model.pt"));  // nothing is visible before Commit
  set.Commit();
  EXPECT_EQ(h, Sha256Hex("weights"));
  EXPECT_EQ(ReadFile(d / "model.pt"), "weights");
  EXPECT_EQ(CountTemps(d), 0);
  fs::remove_all(d);
}

TEST(FileUtil, JsonSealDetectsAChangedNumber) {
  nlohmann::json j = {{"x_scale", {0.1, 1.0 / 3.0}}, {"format", "f"}};
  SealJson(j);
  const fs::path f = "policy.json";
  EXPECT_NO_THROW(CheckJsonSeal(nlohmann::json::parse(j.dump(2)), f));  // round trip
  nlohmann::json bad = j;
  bad["x_scale"][1] = 0.3333333;
  try {
    CheckJsonSeal(bad, f);
    FAIL() << "a changed number passed";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("policy.json: SHA-256"));
  }
  bad.erase(kContentSha256Key);
  EXPECT_THROW(CheckJsonSeal(bad, f), Error);
}

TEST(FileUtil, CheckFileSha256NamesTheFile) {
  const fs::path d = FreshDir("check");
  WriteFileAtomic(d / "policy.pt", "weights");
  EXPECT_NO_THROW(CheckFileSha256(d / "policy.pt", Sha256Hex("weights"), d / "policy.json"));
  WriteFileAtomic(d / "policy.pt", "weightz");
  try {
    CheckFileSha256(d / "policy.pt", Sha256Hex("weights"), d / "policy.json");
    FAIL() << "a modified file passed";
  } catch (const Error& e) {
    EXPECT_THAT(e.what(), HasSubstr("policy.pt: SHA-256 does not match policy.json (file "
                                    "modified or truncated)"));
  }
  fs::remove_all(d);
}

}  // namespace
}  // namespace cwp
